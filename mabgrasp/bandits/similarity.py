"""A similarity kernel over parallel-jaw grasps, and its sparse neighbour lists.

Grasps close in centre and axis angle succeed or fail together (Mahler et al.,
"Dex-Net 1.0: A Cloud-Based Network of 3D Objects for Robust Grasp Planning
Using a Multi-Armed Bandit Model with Correlated Rewards", ICRA 2016, Sec. V).
The kernel here is squared-exponential in the grasp centre ``c`` (grid cells)
and in the axis angle ``psi`` taken modulo pi (a parallel-jaw axis and its
reverse are the same grasp):

    k(i, j) = exp(-|c_i - c_j|^2 / (2 l_c^2) - sin^2(psi_i - psi_j) / (2 l_psi^2)).

``sin^2(psi_i - psi_j)`` is a quarter of the squared chord between the doubled
angles ``(cos 2 psi, sin 2 psi)``, so ``k`` is the plain squared-exponential
kernel of the 4-D embedding ``(c / l_c, (cos 2 psi, sin 2 psi) / (2 l_psi))``:
positive semi-definite, symmetric, 1 on the diagonal, period pi in the angle,
and ``sin(d) ~ d`` makes ``l_psi`` an angle in radians for small differences.

``c`` is the axis centre, or with ``KernelConfig.position = "line"`` the foot
of the perpendicular from a fixed point ``o`` (``GraspFeatures.origin``, by
default the candidates' mean centre) to
the axis line, ``o + ((c - o) . n) n`` with ``n = (-sin psi, cos psi)``: jaws
closing along one line touch the shape at the same contacts wherever the
centre lies on it, and the foot is one point per line (``psi`` and ``psi + pi``
give the same), so candidates on one line get ``k = 1`` while two parallel lines
``d`` apart get the centre kernel's ``exp(-d^2 / (2 l_c^2))``. It is a plain
squared-exponential kernel of the same 4-D embedding with the foot for ``c``.

Only pairs with ``k >= tol`` are kept, as CSR rows (:class:`NeighbourLists`),
found with a cell list on the centres and angle bins (cells and bins of half
the cut-off radius, so a neighbour is in one of the 5 x 5 cells and 5 bins
about an arm's); the build is linear in ``K`` times the mean neighbour count,
never ``K^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from mabgrasp.bandits._neighbours import buckets, count_all, count_rows, fill_rows, truncate
from mabgrasp.errors import ConfigError, check_int


def _check_scale(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class KernelConfig:
    """Parameters of the grasp kernel.

    Parameters
    ----------
    center_scale : float
        ``l_c``, length scale of the grasp centre in grid cells (default 1.5:
        moving the axis by a cell moves both contacts by about a cell, on a
        40 x 40 workspace whose objects span ~20-30 cells).
    angle_scale : float
        ``l_psi``, length scale of the axis angle in radians (default 0.15, ~9
        degrees: at ~10 cells from the centre it moves a contact by ~1.5 cells).
    tol : float
        Pairs with ``k < tol`` are dropped, in (0, 1) (default 0.05; Dex-Net
        1.0 used 0.01). The cut-off radius in the embedding is
        ``sqrt(-2 log tol)``.
    max_neighbors : int or None
        At most this many entries a row (the arm itself included): the cut-off
        is raised until rows average at most this many, and longer rows keep
        their largest weights (see :func:`neighbour_lists`); bounds time and
        memory at large ``K``. None keeps every pair with ``k >= tol``.
    periodic : bool
        Angle distance ``sin(psi_i - psi_j)`` (True) or the plain difference
        ``psi_i - psi_j`` without wrap-around (Dex-Net 1.0's treatment, kept for
        its baseline).
    position : {"center", "line"}
        What ``c`` is: the candidate's axis centre (``"center"``), or the foot
        of the perpendicular from ``GraspFeatures.origin`` (by default the
        candidates' mean centre) to the axis line (``"line"``, periodic angle
        only). Jaws closing along one line meet the
        shape at the same contacts wherever on that line the centre lies, so
        ``"line"`` gives two candidates on one line ``k = 1``; the foot point
        is the same for ``psi`` and ``psi + pi``, so the kernel stays periodic.
    """

    center_scale: float = 1.5
    angle_scale: float = 0.15
    tol: float = 0.05
    max_neighbors: int | None = None
    periodic: bool = True
    position: str = "center"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_scale", _check_scale("center_scale", self.center_scale))
        object.__setattr__(self, "angle_scale", _check_scale("angle_scale", self.angle_scale))
        try:
            tol = float(self.tol)
        except (TypeError, ValueError):
            raise ConfigError(f"tol must be a number in (0, 1), got {self.tol!r}") from None
        if not 0.0 < tol < 1.0:
            raise ConfigError(f"tol must be in (0, 1), got {self.tol!r}")
        object.__setattr__(self, "tol", tol)
        if self.max_neighbors is not None:
            object.__setattr__(
                self, "max_neighbors", check_int("max_neighbors", self.max_neighbors, 1)
            )
        if not isinstance(self.periodic, bool):
            raise ConfigError(f"periodic must be a bool, got {self.periodic!r}")
        if self.position not in ("center", "line"):
            raise ConfigError(f"position must be 'center' or 'line', got {self.position!r}")
        if self.position == "line" and not self.periodic:
            raise ConfigError("position='line' needs the periodic angle")

    @property
    def radius(self) -> float:
        """Cut-off radius in the scaled embedding: ``k >= tol`` iff ``d <= radius``."""
        return math.sqrt(-2.0 * math.log(self.tol))


@dataclass(frozen=True)
class GraspFeatures:
    """The kernel's input: grasp centres and axis angles of ``K`` arms.

    Attributes
    ----------
    centers : (K, 2) float64
        Axis centres in grid cells (``CandidateGrasps.centers``).
    angles : (K,) float64
        Axis angles in radians (``CandidateGrasps.angles``, in [0, pi)).
    origin : (2,) float64
        Reference point of the line position (cells); default: the mean of
        ``centers``. A subset of a problem passes the whole problem's, so its
        kernel values are the whole problem's.
    """

    centers: np.ndarray = field(repr=False)
    angles: np.ndarray = field(repr=False)
    origin: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(self.centers, dtype=np.float64)
        a = np.ascontiguousarray(self.angles, dtype=np.float64).ravel()
        if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] != a.shape[0] or a.shape[0] < 1:
            raise ConfigError(
                f"centers must be (K, 2) and angles (K,), got {c.shape} and {a.shape}"
            )
        if not (np.isfinite(c).all() and np.isfinite(a).all()):
            raise ConfigError("grasp centres and angles must be finite")
        o = c.mean(axis=0) if self.origin is None else np.asarray(self.origin, np.float64)
        if o.shape != (2,) or not np.isfinite(o).all():
            raise ConfigError(f"origin must be 2 finite numbers, got {self.origin!r}")
        object.__setattr__(self, "centers", c)
        object.__setattr__(self, "angles", a)
        object.__setattr__(self, "origin", o)

    @property
    def n_arms(self) -> int:
        return int(self.angles.shape[0])

    @classmethod
    def of(cls, obj) -> GraspFeatures:
        """Features of anything with ``centers`` and ``angles`` (candidates, a context)."""
        if isinstance(obj, GraspFeatures):
            return obj
        centers, angles = getattr(obj, "centers", None), getattr(obj, "angles", None)
        if centers is None or angles is None:
            raise ConfigError("correlated policies need grasp centres and angles")
        return cls(centers, angles, getattr(obj, "origin", None))


def _positions(cfg: KernelConfig, x: GraspFeatures, origin: np.ndarray) -> np.ndarray:
    """(K, 2) ``c`` in cells: the centres, or the axis lines' feet from ``origin``."""
    if cfg.position == "center":
        return x.centers
    n = np.stack([-np.sin(x.angles), np.cos(x.angles)], axis=1)
    rho = ((x.centers - origin) * n).sum(axis=1)
    return origin + rho[:, None] * n


def _embed(cfg: KernelConfig, x: GraspFeatures, origin: np.ndarray | None = None) -> np.ndarray:
    """(K, 4) points whose squared distance is the kernel's exponent times 2
    (``origin``, the lines' reference point, defaults to ``x.origin``)."""
    u = (
        _positions(cfg, x, cast(np.ndarray, x.origin if origin is None else origin))
        / cfg.center_scale
    )
    if cfg.periodic:
        w = np.stack([np.cos(2.0 * x.angles), np.sin(2.0 * x.angles)], axis=1)
        w /= 2.0 * cfg.angle_scale
    else:
        w = np.stack([x.angles / cfg.angle_scale, np.zeros_like(x.angles)], axis=1)
    return np.ascontiguousarray(np.concatenate([u, w], axis=1))


def grasp_kernel(cfg: KernelConfig, x: GraspFeatures, y: GraspFeatures | None = None) -> np.ndarray:
    """Dense kernel matrix ``k(x_i, y_j)`` (for tests and small problems).

    Parameters
    ----------
    cfg : KernelConfig
    x, y : GraspFeatures
        ``y`` defaults to ``x``.

    Returns
    -------
    (n, m) float64
        No cut-off at ``tol`` (that is :func:`neighbour_lists`).
    """
    ex = _embed(cfg, x)
    ey = ex if y is None else _embed(cfg, y, x.origin)
    d2 = ((ex[:, None, :] - ey[None, :, :]) ** 2).sum(axis=2)
    return np.exp(-0.5 * d2)


@dataclass(frozen=True)
class NeighbourLists:
    """Sparse kernel rows: arm ``i``'s neighbours ``indices[indptr[i]:indptr[i+1]]``
    with weights ``weights[...]`` (``k >= tol``; the arm itself, weight 1, first).

    Attributes
    ----------
    indptr : (K + 1,) int64
    indices : (nnz,) int32
    weights : (nnz,) float32
        Memory: ``8 (K + 1) + 8 nnz`` bytes.
    tol : float
        The cut-off used (``KernelConfig.tol``, or higher under ``max_neighbors``).
    """

    indptr: np.ndarray = field(repr=False)
    indices: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    tol: float = 0.0

    @property
    def n_arms(self) -> int:
        return int(self.indptr.shape[0] - 1)

    @property
    def nbytes(self) -> int:
        return int(self.indptr.nbytes + self.indices.nbytes + self.weights.nbytes)

    def mean_degree(self) -> float:
        return float(self.indices.shape[0]) / max(1, self.n_arms)

    def pairs(self, distinct: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The lists as ``(rows, cols, weights)``, one entry per ``(i, j)`` kept,
        each ``(nnz,)``; ``distinct`` drops each arm's own entry (``i == j``)."""
        rows = np.repeat(np.arange(self.n_arms), np.diff(self.indptr))
        if not distinct:
            return rows, self.indices, self.weights
        keep = rows != self.indices
        return rows[keep], self.indices[keep], self.weights[keep]

    def dense(self) -> np.ndarray:
        """(K, K) float64 matrix with zeros off the lists (tests, small K)."""
        out = np.zeros((self.n_arms, self.n_arms))
        rows, cols, weights = self.pairs(distinct=False)
        out[rows, cols] = weights
        return out


def neighbour_lists(cfg: KernelConfig, x: GraspFeatures) -> NeighbourLists:
    """All pairs with ``k >= cfg.tol``, as CSR rows (built once per problem).

    A cell list over the scaled centres and, in the periodic case, angle bins
    on the circle of doubled angles (cells and bins half the reach, scanned
    two either side) give each arm the few buckets its neighbours can be in
    (:mod:`mabgrasp.bandits._neighbours`). A first pass counts the rows (each
    pair once), a second fills each row into its own slice, blocks of rows on
    threads; the memory is exactly ``8 (K + 1) + 8 nnz`` bytes (int64 row
    pointers, int32 indices, float32 weights) plus ``O(K)`` scratch, and the
    lists do not depend on the threads.

    With ``cfg.max_neighbors = m`` the cost and memory stay linear in ``K``:
    the cut-off is raised (``tol`` up, the reach down) until a sample of 2,000
    rows averages at most ``m``, and rows still longer keep their ``m``
    largest weights; memory is then at most ``8 (K + 1) + 8 K m`` bytes. The
    tolerance used is :attr:`NeighbourLists.tol`.

    Parameters
    ----------
    cfg : KernelConfig
    x : GraspFeatures

    Returns
    -------
    NeighbourLists
    """
    emb = _embed(cfg, x)
    r = cfg.radius
    k = x.n_arms
    m = cfg.max_neighbors
    grid = buckets(cfg, x, emb, r)
    if m is not None and k > m:
        rows = np.random.default_rng(0).permutation(k)[: min(k, 2000)]
        for _ in range(8):
            mean = float(count_rows(grid, r * r, rows).mean())
            if mean <= m:
                break
            # Row lengths grow about as the cube of the reach (centres on an
            # area, angles on a circle).
            r *= 0.97 * (m / mean) ** (1.0 / 3.0)
            grid = buckets(cfg, x, emb, r)
    r2 = r * r
    counts = np.empty(k, np.int64)
    counts[grid.order] = count_all(grid, r2)
    indptr = np.zeros(k + 1, np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices, weights = fill_rows(grid, r2, indptr)
    if m is not None and np.diff(indptr).max() > m:
        indptr, indices, weights = truncate(indptr, indices, weights, int(m))
    return NeighbourLists(
        indptr=indptr, indices=indices, weights=weights, tol=float(math.exp(-0.5 * r * r))
    )
