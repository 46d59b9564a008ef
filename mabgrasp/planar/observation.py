"""Observation model: which SDF values the robot measured and how noisy they are.

Two models (``ObservationConfig.model``):

``"dense"`` (default, the paper's text, Laskey et al. Sec. III)
    An occupancy map (1 where the point cloud was observed, 0 where it was not)
    and a measurement-noise map giving, per cell, the variance of zero-mean
    Gaussian noise added to the observed signed-distance value, drawn
    uniformly at random; a missing wedge and random dropout remove cells.

``"quadtree"`` (the MATLAB code behind the paper's figures)
    Observed points are quadtree cell centres on a finer grid (the code's
    80-cell grid for ``M = 40``); their values are the exact SDF, and the noise
    map is only the GP's per-point noise variance (nothing is added to the
    values). Near-surface points get variance ``surface_var * U(0, 1)`` and a
    fraction ``surface_drop`` of them is lost, interior points are kept with
    probability ``interior_keep``, and a square block occludes every
    near-surface or interior point inside it (``../shared/paper-protocol.md``,
    read from ``add_noise_to_tsdf.m`` and ``shape_params_from_tsdf_quadtree.m``
    of jeffmahler/GPIS, commit 38a95ae). The fine grid's SDF is the bilinear
    interpolation of the workspace SDF (the code computed its 80-grid TSDF
    from the image itself), so near-surface and interior points are classified
    as the code did, on an approximation of its grid.

All lengths are in cells of the ``M x M`` workspace and all variances in
cells^2. The code worked on an 80-cell grid and sampled on the 40-cell one, so
its distances are halved and its variances quartered here (0.4 -> 0.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.planar.shapes import Shape

MODELS = ("dense", "quadtree")


def _finite(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class ObservationConfig:
    """How the object is observed.

    Parameters
    ----------
    model : {"dense", "quadtree"}
        ``"dense"`` (default): every grid cell, noisy values (the paper's text).
        ``"quadtree"``: the MATLAB code's model (see the module docstring).
    noise_max : float
        ``dense``: per-cell noise variances are drawn from ``U(0, noise_max)``
        (cells^2) and that noise is added to the observed values.
    wedge_angle : float
        ``dense``: angular width (rad) of a missing wedge of the point cloud,
        centred on the centre of mass: every cell whose bearing from the centre
        of mass lies within the wedge is unobserved. 0 disables it.
    wedge_direction : float
        ``dense``: bearing (rad) of the wedge's bisector, from the +x axis.
    dropout : float
        ``dense``: probability that any other cell is unobserved, in [0, 1).
    upsample : int
        ``quadtree``: the observation grid has ``upsample * M`` cells a side (the
        code: 80 for M = 40, so 2). The fine grid's 0-based index ``q`` is the
        workspace coordinate ``(q - upsample + 1) / upsample``, as the code
        sampled its 80-grid at ``2 * [1..40]``. Quadtree blocks are at least
        ``upsample`` fine cells (the code's ``quad_min_dim = 2``).
    surface_var : float
        ``quadtree``: near-surface points get GP noise variance
        ``surface_var * U(0, 1)`` (code: 0.4 on the 80-grid = 0.1 here).
    surface_drop : float
        ``quadtree``: fraction of near-surface points lost, in [0, 1] (code: 0.2).
    far_var : float
        ``quadtree``: GP noise variance of every other kept point (code: 0.4 = 0.1).
    interior_keep : float
        ``quadtree``: probability that an interior point is kept, in [0, 1]
        (code: ``interiorRate = 0.1``).
    interior_level : float
        ``quadtree``: points with SDF below this are interior (code: -0.5 = -0.25).
    surface_band, surface_window : float
        ``quadtree``: a point is near the surface when the box of half-side
        ``surface_window`` (cells) around it holds a fine-grid value with
        ``|SDF| < surface_band`` (code: ``edgeWin = 2`` 80-cells = 1, 0.6 = 0.3).
    block : tuple of two floats, or ()
        ``quadtree``: ``(low, high)``: every near-surface or interior point (box
        minimum of the SDF below ``surface_band``) with both coordinates in
        ``[low, high]`` is removed. The code's 80-grid rows and columns 26-79
        (1-based) are ``(12.0, 38.5)`` here. ``()`` (default) disables it.
    """

    model: str = "dense"
    noise_max: float = 0.1
    wedge_angle: float = math.pi / 6
    wedge_direction: float = math.pi / 4
    dropout: float = 0.05
    upsample: int = 2
    surface_var: float = 0.1
    surface_drop: float = 0.2
    far_var: float = 0.1
    interior_keep: float = 0.1
    interior_level: float = -0.25
    surface_band: float = 0.3
    surface_window: float = 1.0
    block: tuple = ()

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ConfigError(f"model must be one of {', '.join(MODELS)}, got {self.model!r}")
        for name in ("noise_max", "wedge_angle", "wedge_direction", "dropout", "surface_var",
                     "surface_drop", "far_var", "interior_keep", "interior_level",
                     "surface_band", "surface_window"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        object.__setattr__(self, "upsample", check_int("upsample", self.upsample, 1))
        for name in ("noise_max", "surface_var", "far_var", "surface_band", "surface_window"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not 0 <= self.wedge_angle < 2 * math.pi:
            raise ConfigError(f"wedge_angle must be in [0, 2*pi), got {self.wedge_angle!r}")
        if not 0 <= self.dropout < 1:
            raise ConfigError(f"dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("surface_drop", "interior_keep"):
            if not 0 <= getattr(self, name) <= 1:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        block = self.block
        if not isinstance(block, tuple | list) or len(block) not in (0, 2):
            raise ConfigError(f"block must be () or (low, high), got {block!r}")
        block = tuple(_finite("block", v) for v in block)
        if block and block[0] > block[1]:
            raise ConfigError(f"block must have low <= high, got {block!r}")
        object.__setattr__(self, "block", block)


@dataclass(frozen=True)
class Observation:
    """What the robot measured.

    Attributes
    ----------
    occupancy : (M, M) bool
        True where the cell was observed (``quadtree``: the cell nearest to an
        observed point).
    noise_var : (M, M) float64
        Measurement-noise variance per cell (used where observed).
    sdf_obs : (M, M) float64
        Observed SDF values; NaN where unobserved.
    points : (n, 2) float64 or None
        ``quadtree``: observed points ``(x, y)`` in workspace coordinates (off
        the grid); the GPIS conditions on these instead of the occupied cells.
    values : (n,) float64 or None
        Exact SDF at ``points`` (cells).
    point_var : (n,) float64 or None
        GP noise variance of each point (cells^2).
    normals : (n, 2) float64 or None
        SDF gradient at ``points`` (central differences on the fine grid, as
        the code's ``tsdf_gradient``), for gradient observations.
    """

    occupancy: np.ndarray = field(repr=False)
    noise_var: np.ndarray = field(repr=False)
    sdf_obs: np.ndarray = field(repr=False)
    points: np.ndarray | None = field(default=None, repr=False)
    values: np.ndarray | None = field(default=None, repr=False)
    point_var: np.ndarray | None = field(default=None, repr=False)
    normals: np.ndarray | None = field(default=None, repr=False)

    @property
    def grid_size(self) -> int:
        return int(self.occupancy.shape[0])


def observe(shape: Shape, config: ObservationConfig, rng: np.random.Generator) -> Observation:
    """Simulate an observation of ``shape``.

    Parameters
    ----------
    shape : Shape
    config : ObservationConfig
    rng : numpy.random.Generator

    Returns
    -------
    Observation
    """
    if config.model == "quadtree":
        return _observe_quadtree(shape, config, rng)
    m = shape.grid_size
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    bearing = np.arctan2(gy - shape.com[1], gx - shape.com[0])
    occ = np.ones((m, m), dtype=bool)
    if config.wedge_angle > 0:
        diff = np.angle(np.exp(1j * (bearing - config.wedge_direction)))
        occ &= np.abs(diff) > config.wedge_angle / 2
    if config.dropout > 0:
        occ &= rng.random((m, m)) >= config.dropout
    noise_var = rng.uniform(0.0, config.noise_max, size=(m, m))
    noise = rng.standard_normal((m, m)) * np.sqrt(noise_var)
    sdf_obs = np.where(occ, shape.sdf + noise, np.nan)
    return Observation(occupancy=occ, noise_var=noise_var, sdf_obs=sdf_obs)


def fine_sdf(sdf: np.ndarray, upsample: int) -> np.ndarray:
    """The SDF on the ``upsample * M`` observation grid (bilinear, in cells of M).

    Fine index ``q`` is workspace coordinate ``(q - upsample + 1) / upsample``;
    coordinates below 0 take the border value (the border is background).

    Parameters
    ----------
    sdf : (M, M) float
    upsample : int

    Returns
    -------
    (upsample*M, upsample*M) float64
    """
    m = sdf.shape[0]
    c = (np.arange(upsample * m, dtype=np.float64) - upsample + 1) / upsample
    c = np.clip(c, 0.0, m - 1.0)
    i = np.minimum(c.astype(np.int64), m - 2)
    f = c - i
    rows = sdf[i] * (1.0 - f)[:, None] + sdf[i + 1] * f[:, None]
    return rows[:, i] * (1.0 - f)[None, :] + rows[:, i + 1] * f[None, :]


def quadtree_centers(outside: np.ndarray, min_block: int) -> np.ndarray:
    """Cell centres of the quadtree decomposition of a binary mask.

    The mask is padded with ``True`` (background) to the next power of two and
    split until every block is uniform or ``min_block`` wide (MATLAB's
    ``qtdecomp(mask, 0.1, [min_block, size])`` as the code called it). A block
    with top-left corner ``p`` and side ``s`` has centre ``p + s // 2``, moved
    back by the padding and clipped to the grid, as in the code's
    ``quadtree_decomp_tsdf.m`` (clipping can repeat a centre).

    Parameters
    ----------
    outside : (n, n) bool
    min_block : int

    Returns
    -------
    (c, 2) int64
        Centres as ``(row, col)`` indices into ``outside``.
    """
    n = outside.shape[0]
    size = 1 << max(0, (n - 1).bit_length())
    pad = (size - n) // 2
    full = np.ones((size, size), dtype=bool)
    full[pad:pad + n, pad:pad + n] = outside
    csum = np.zeros((size + 1, size + 1), dtype=np.int64)
    csum[1:, 1:] = np.cumsum(np.cumsum(full, axis=0), axis=1)
    out = []
    stack = [(0, 0, size)]
    while stack:
        r, c, s = stack.pop()
        total = csum[r + s, c + s] - csum[r, c + s] - csum[r + s, c] + csum[r, c]
        if 0 < total < s * s and s > min_block:
            h = s // 2
            stack.extend(((r, c, h), (r, c + h, h), (r + h, c, h), (r + h, c + h, h)))
        else:
            out.append((r + s // 2 - pad, c + s // 2 - pad))
    return np.clip(np.array(out, dtype=np.int64), 0, n - 1)


def _observe_quadtree(shape: Shape, cfg: ObservationConfig, rng: np.random.Generator):
    m = shape.grid_size
    u = cfg.upsample
    fine = fine_sdf(shape.sdf, u)
    centres = quadtree_centers(fine > 0, u)
    rows, cols = centres[:, 0], centres[:, 1]
    w = int(round(cfg.surface_window * u))
    win_min = ndimage.minimum_filter(fine, size=2 * w + 1, mode="nearest")[rows, cols]
    win_abs = ndimage.minimum_filter(np.abs(fine), size=2 * w + 1, mode="nearest")[rows, cols]
    value = fine[rows, cols]
    x = (cols - u + 1) / u
    y = (rows - u + 1) / u
    n = value.size
    var = np.full(n, cfg.far_var)
    keep = np.ones(n, dtype=bool)
    blocked = np.zeros(n, dtype=bool)
    if cfg.block:
        lo, hi = cfg.block
        blocked = (win_min < cfg.surface_band) & (x >= lo) & (x <= hi) & (y >= lo) & (y <= hi)
    interior = ~blocked & (value < cfg.interior_level)
    surface = ~blocked & ~interior & (win_abs < cfg.surface_band)
    # One uniform per point for each decision, drawn for every point so the
    # stream does not depend on which branch a point falls in.
    u_keep, u_var, u_drop = rng.random((3, n))
    keep &= ~blocked
    keep &= ~interior | (u_keep < cfg.interior_keep)
    var[surface] = cfg.surface_var * u_var[surface]
    keep &= ~surface | (u_drop >= cfg.surface_drop)
    gy, gx = np.gradient(fine, 1.0 / u)
    pts = np.stack([x[keep], y[keep]], axis=1)
    vals = value[keep]
    pvar = var[keep]
    nrm = np.stack([gx[rows, cols][keep], gy[rows, cols][keep]], axis=1)
    occ = np.zeros((m, m), dtype=bool)
    noise_var = np.zeros((m, m))
    sdf_obs = np.full((m, m), np.nan)
    ci = np.clip(np.rint(pts).astype(np.int64), 0, m - 1)
    occ[ci[:, 1], ci[:, 0]] = True
    noise_var[ci[:, 1], ci[:, 0]] = pvar
    sdf_obs[ci[:, 1], ci[:, 0]] = vals
    return Observation(occupancy=occ, noise_var=noise_var, sdf_obs=sdf_obs, points=pts,
                       values=vals, point_var=pvar, normals=nrm)
