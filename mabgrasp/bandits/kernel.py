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

Only pairs with ``k >= tol`` are kept, as CSR rows (:class:`NeighbourLists`),
found with a cell list on the centres (cells of the cut-off radius, so a
neighbour is in one of the 3 x 3 cells about an arm) and angle bins; the build
is linear in ``K`` times the mean neighbour count, never ``K^2``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from mabgrasp.errors import ConfigError, check_int


def _check_scale(name: str, value: object) -> float:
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
    """

    center_scale: float = 1.5
    angle_scale: float = 0.15
    tol: float = 0.05
    max_neighbors: int | None = None
    periodic: bool = True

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
            object.__setattr__(self, "max_neighbors",
                               check_int("max_neighbors", self.max_neighbors, 1))
        if not isinstance(self.periodic, bool):
            raise ConfigError(f"periodic must be a bool, got {self.periodic!r}")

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
    """

    centers: np.ndarray = field(repr=False)
    angles: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(self.centers, dtype=np.float64)
        a = np.ascontiguousarray(self.angles, dtype=np.float64).ravel()
        if c.ndim != 2 or c.shape[1] != 2 or c.shape[0] != a.shape[0] or a.shape[0] < 1:
            raise ConfigError(f"centers must be (K, 2) and angles (K,), got {c.shape} and "
                              f"{a.shape}")
        if not (np.isfinite(c).all() and np.isfinite(a).all()):
            raise ConfigError("grasp centres and angles must be finite")
        object.__setattr__(self, "centers", c)
        object.__setattr__(self, "angles", a)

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
        return cls(centers, angles)


def _embed(cfg: KernelConfig, x: GraspFeatures) -> np.ndarray:
    """(K, 4) points whose squared distance is the kernel's exponent times 2."""
    u = x.centers / cfg.center_scale
    if cfg.periodic:
        w = np.stack([np.cos(2.0 * x.angles), np.sin(2.0 * x.angles)], axis=1)
        w /= 2.0 * cfg.angle_scale
    else:
        w = np.stack([x.angles / cfg.angle_scale, np.zeros_like(x.angles)], axis=1)
    return np.ascontiguousarray(np.concatenate([u, w], axis=1))


def grasp_kernel(cfg: KernelConfig, x: GraspFeatures, y: GraspFeatures | None = None
                 ) -> np.ndarray:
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
    ey = ex if y is None else _embed(cfg, y)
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

    def dense(self) -> np.ndarray:
        """(K, K) float64 matrix with zeros off the lists (tests, small K)."""
        k = self.n_arms
        out = np.zeros((k, k))
        rows = np.repeat(np.arange(k), np.diff(self.indptr))
        out[rows, self.indices] = self.weights
        return out


@numba.njit(cache=True)
def _cell_lists(emb, cell, nx, ny, nb, bin_of):
    """Arms sorted by (x cell, y cell, angle bin): order and start of each bucket."""
    k = emb.shape[0]
    key = np.empty(k, np.int64)
    x0 = emb[:, 0].min()
    y0 = emb[:, 1].min()
    for i in range(k):
        cx = min(int((emb[i, 0] - x0) / cell), nx - 1)
        cy = min(int((emb[i, 1] - y0) / cell), ny - 1)
        key[i] = (cx * ny + cy) * nb + bin_of[i]
    order = np.argsort(key, kind="mergesort")
    start = np.zeros(nx * ny * nb + 1, np.int64)
    for i in range(k):
        start[key[i] + 1] += 1
    for b in range(nx * ny * nb):
        start[b + 1] += start[b]
    return key, order, start


@numba.njit(cache=True)
def _scan(es, r2, key, start, nx, ny, nb, sub, bins_wrap, fill, cursor, idx, weights, order):
    """One pass over the pairs of neighbouring buckets, each pair once.

    ``es`` is the embedding in bucket order (contiguous buckets: the inner loop
    streams memory). Pass 1 (``fill`` False) counts each row into ``cursor``;
    pass 2 writes both ends of every pair at the rows' cursors.
    """
    k = es.shape[0]
    span = sub if nb > 1 else 0
    for s in range(k):
        b = key[s]
        ab = b % nb
        cy = (b // nb) % ny
        cx = b // (nb * ny)
        i = order[s]
        for gx in range(max(cx - sub, 0), min(cx + sub + 1, nx)):
            for gy in range(max(cy - sub, 0), min(cy + sub + 1, ny)):
                # nb is 1 or > 2 sub, so the bins ab - sub ... ab + sub are distinct.
                for db in range(-span, span + 1):
                    gb = ab + db
                    if bins_wrap:
                        gb %= nb
                    elif gb < 0 or gb >= nb:
                        continue
                    bucket = (gx * ny + gy) * nb + gb
                    # The neighbour relation between buckets is symmetric: take
                    # each unordered pair of buckets (and of arms) once.
                    if bucket < b:
                        continue
                    t0 = s + 1 if bucket == b else start[bucket]
                    for t in range(t0, start[bucket + 1]):
                        d2 = 0.0
                        for c in range(4):
                            d = es[s, c] - es[t, c]
                            d2 += d * d
                        if d2 <= r2:
                            j = order[t]
                            if fill:
                                w = math.exp(-0.5 * d2)
                                idx[cursor[i]] = j
                                weights[cursor[i]] = w
                                cursor[i] += 1
                                idx[cursor[j]] = i
                                weights[cursor[j]] = w
                                cursor[j] += 1
                            else:
                                cursor[i] += 1
                                cursor[j] += 1


@numba.njit(cache=True)
def _truncate(indptr, indices, weights, m):
    """Keep the ``m`` largest weights of each row (the arm itself stays first)."""
    k = indptr.shape[0] - 1
    new_ptr = np.zeros(k + 1, np.int64)
    for i in range(k):
        new_ptr[i + 1] = new_ptr[i] + min(m, indptr[i + 1] - indptr[i])
    out_i = np.empty(new_ptr[k], np.int32)
    out_w = np.empty(new_ptr[k], np.float32)
    for i in range(k):
        lo, hi = indptr[i], indptr[i + 1]
        keep = new_ptr[i + 1] - new_ptr[i]
        out_i[new_ptr[i]] = indices[lo]
        out_w[new_ptr[i]] = weights[lo]
        if keep == hi - lo:
            out_i[new_ptr[i] : new_ptr[i + 1]] = indices[lo:hi]
            out_w[new_ptr[i] : new_ptr[i + 1]] = weights[lo:hi]
        elif keep > 1:
            # The (keep - 1)-th largest weight, in O(row), then the entries
            # above it and as many equal to it as fit, in row order.
            cut = -np.partition(-weights[lo + 1 : hi], keep - 2)[keep - 2]
            above = 0
            for t in range(lo + 1, hi):
                above += weights[t] > cut
            ties = keep - 1 - above
            p = new_ptr[i] + 1
            for t in range(lo + 1, hi):
                w = weights[t]
                if w > cut or (w == cut and ties > 0):
                    if w == cut:
                        ties -= 1
                    out_i[p] = indices[t]
                    out_w[p] = w
                    p += 1
    return new_ptr, out_i, out_w


@numba.njit(cache=True)
def _count_rows(es, r2, key, start, nx, ny, nb, sub, bins_wrap, rows):
    """Row lengths (the arm itself included) of the sorted positions ``rows``."""
    span = sub if nb > 1 else 0
    out = np.zeros(rows.shape[0], np.int64)
    for q in range(rows.shape[0]):
        s = rows[q]
        b = key[s]
        ab = b % nb
        cy = (b // nb) % ny
        cx = b // (nb * ny)
        n = 0
        for gx in range(max(cx - sub, 0), min(cx + sub + 1, nx)):
            for gy in range(max(cy - sub, 0), min(cy + sub + 1, ny)):
                for db in range(-span, span + 1):
                    gb = ab + db
                    if bins_wrap:
                        gb %= nb
                    elif gb < 0 or gb >= nb:
                        continue
                    bucket = (gx * ny + gy) * nb + gb
                    for t in range(start[bucket], start[bucket + 1]):
                        d2 = 0.0
                        for c in range(4):
                            d = es[s, c] - es[t, c]
                            d2 += d * d
                        n += d2 <= r2
        out[q] = n
    return out


#: Cells and bins are 1/_SUB of the reach, scanned +-_SUB: fewer candidates
#: than cells of the whole reach scanned +-1 (25/4 against 9 reach^2 in area).
_SUB = 2


def _buckets(cfg: KernelConfig, x: GraspFeatures, emb: np.ndarray, r: float) -> tuple:
    """The cell list at reach ``r``: sorted embedding, keys, bucket starts, grid."""
    k = x.n_arms
    sub = _SUB
    cell = r / sub
    nx = max(1, min(int(np.ptp(emb[:, 0]) / cell) + 1, 4096))
    ny = max(1, min(int(np.ptp(emb[:, 1]) / cell) + 1, 4096))
    if cfg.periodic and cfg.angle_scale * r < 1.0:
        # |sin(dpsi)| <= l_psi r: dpsi within asin(l_psi r) of 0 or pi.
        width = math.asin(cfg.angle_scale * r)
        nb = max(1, min(int(sub * math.pi / width), 256))
        phase = np.mod(x.angles, math.pi)
        bin_of = np.minimum((phase / math.pi * nb).astype(np.int64), nb - 1)
        wrap = True
    elif not cfg.periodic:
        width = cfg.angle_scale * r
        lo = float(x.angles.min())
        nb = max(1, min(int(sub * float(np.ptp(x.angles)) / width) + 1, 4096))
        bin_of = np.minimum(((x.angles - lo) / (width / sub)).astype(np.int64), nb - 1)
        wrap = False
    else:
        nb, bin_of, wrap = 1, np.zeros(k, np.int64), True
    if nb <= 2 * sub:
        nb, bin_of = 1, np.zeros(k, np.int64)
    key, order, start = _cell_lists(emb, cell, nx, ny, nb, bin_of)
    es = np.ascontiguousarray(emb[order])
    key_s = np.ascontiguousarray(key[order])
    return es, key_s, order, start, nx, ny, nb, sub, wrap


def neighbour_lists(cfg: KernelConfig, x: GraspFeatures) -> NeighbourLists:
    """All pairs with ``k >= cfg.tol``, as CSR rows (built once per problem).

    A cell list over the scaled centres and, in the periodic case, angle bins
    on the circle of doubled angles (cells and bins half the reach, scanned
    two either side) give each arm the few buckets its neighbours can be in;
    each pair of buckets, and of arms, is visited once. Two passes (count,
    then fill) make the memory exactly ``8 (K + 1) + 8 nnz`` bytes plus
    ``O(K)`` scratch.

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
    grid = _buckets(cfg, x, emb, r)
    if m is not None and k > m:
        rows = np.random.default_rng(0).permutation(k)[: min(k, 2000)]
        for _ in range(8):
            es, key_s, order, start, nx, ny, nb, sub, wrap = grid
            mean = float(_count_rows(es, r * r, key_s, start, nx, ny, nb, sub, wrap,
                                     rows).mean())
            if mean <= m:
                break
            # Row lengths grow about as the cube of the reach (centres on an
            # area, angles on a circle).
            r *= 0.97 * (m / mean) ** (1.0 / 3.0)
            grid = _buckets(cfg, x, emb, r)
    es, key_s, order, start, nx, ny, nb, sub, wrap = grid
    counts = np.ones(k, np.int64)  # the arm itself
    r2 = r * r
    dummy_i, dummy_w = np.empty(0, np.int32), np.empty(0, np.float32)
    _scan(es, r2, key_s, start, nx, ny, nb, sub, wrap, False, counts, dummy_i, dummy_w, order)
    indptr = np.zeros(k + 1, np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(indptr[-1], np.int32)
    weights = np.empty(indptr[-1], np.float32)
    # The arm itself first, weight 1 (k(i, i) = 1 exactly).
    indices[indptr[:-1]] = np.arange(k, dtype=np.int32)
    weights[indptr[:-1]] = 1.0
    cursor = indptr[:-1] + 1
    _scan(es, r2, key_s, start, nx, ny, nb, sub, wrap, True, cursor, indices, weights, order)
    if m is not None and np.diff(indptr).max() > m:
        indptr, indices, weights = _truncate(indptr, indices, weights, int(m))
    return NeighbourLists(indptr=indptr, indices=indices, weights=weights,
                          tol=float(math.exp(-0.5 * r * r)))
