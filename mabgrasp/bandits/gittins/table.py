"""Tables of Gittins indices: :class:`GittinsTable`, and its build by
calibration over a grid of retirement rates (:func:`build_table`; the algorithm
and its accuracy are described in :mod:`mabgrasp.bandits.gittins`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from mabgrasp.bandits.gittins.indices import _bl_index
from mabgrasp.bandits.gittins.loops import _calib_block, _newton_many
from mabgrasp.bandits.gittins.params import (
    _UPDATES_PER_S,
    _check_gamma,
    _check_max_n,
    _check_params,
    _default_n_lambda,
    _horizon,
    default_max_n,
)
from mabgrasp.errors import GittinsError, check_int, check_positive

#: Bump whenever a change alters tabulated values, so stale cache files are ignored.
ALGORITHM_VERSION = 1


@dataclass(frozen=True, eq=False)
class GittinsTable:
    """Tabulated Gittins indices for one discount factor.

    Attributes
    ----------
    gamma : float
        Discount factor.
    max_n : int
        Largest ``alpha + beta`` in the table.
    table : (max_n, max_n) float64, read-only
        ``table[a, b]`` is the index of ``Beta(a, b)`` for integers ``a, b >= 1``
        with ``a + b <= max_n`` (the Beta(1, 1) prior plus counts); NaN elsewhere.
    error_bound : float
        Largest certified bracket width (chord upper bound minus tangent lower
        bound) of the truncated problem: a rigorous but pessimistic bound on the
        grid error, first order in the grid spacing.
    error_estimate : float
        A posteriori estimate of the total error: the largest change when the
        grid of rates is halved (the tangent bound converges like ``h**3``, so the
        full grid is typically ~8x better than this) plus the largest change at
        probe states on the deepest diagonal when the truncation depth is doubled.
    horizon : int
        Lattice depth below diagonal ``max_n`` at which learning is switched off.
    n_lambda : int
        Number of retirement rates in the calibration grid.
    version : int
        :data:`ALGORITHM_VERSION` that produced the table.

    Notes
    -----
    :meth:`index` looks integer states inside the table up and uses
    :func:`brezzi_lai_index` for all others (non-integer parameters or
    ``alpha + beta > max_n``).
    """

    gamma: float
    max_n: int
    table: np.ndarray
    error_bound: float
    error_estimate: float
    horizon: int
    n_lambda: int
    version: int = ALGORITHM_VERSION

    def __post_init__(self) -> None:
        tab = np.array(self.table, dtype=np.float64)
        tab.setflags(write=False)
        object.__setattr__(self, "table", tab)

    def index(self, alpha: np.ndarray | float, beta: np.ndarray | float) -> np.ndarray:
        """Indices of ``Beta(alpha, beta)`` posteriors, vectorised.

        Parameters
        ----------
        alpha, beta : array_like of float, broadcastable
            Positive Beta parameters.

        Returns
        -------
        numpy.ndarray, broadcast shape
            Table values where ``alpha, beta`` are integers with
            ``alpha + beta <= max_n``; the Brezzi–Lai (2002) approximation
            (:func:`brezzi_lai_index`) elsewhere.
        """
        a = _check_params("alpha", alpha)
        b = _check_params("beta", beta)
        a, b = np.broadcast_arrays(a, b)
        exact = (a == np.floor(a)) & (b == np.floor(b)) & (a + b <= self.max_n)
        out = np.empty(a.shape)
        if np.any(exact):
            out[exact] = self.table[a[exact].astype(np.int64), b[exact].astype(np.int64)]
        if not np.all(exact):
            out[~exact] = _bl_index(a[~exact], b[~exact], self.gamma)
        return out

    def index_one(self, alpha: float, beta: float) -> float:
        """Index of one state, without argument checks (the policies' hot path)."""
        if alpha.is_integer() and beta.is_integer() and alpha + beta <= self.max_n:
            return float(self.table[int(alpha), int(beta)])
        return float(_bl_index(alpha, beta, self.gamma))

    def in_table(self, alpha: np.ndarray | float, beta: np.ndarray | float) -> np.ndarray:
        """Boolean mask (broadcast shape) of the states :meth:`index` looks up."""
        a, b = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(beta, float))
        return (a >= 1) & (b >= 1) & (a == np.floor(a)) & (b == np.floor(b)) & (a + b <= self.max_n)


def build_table(
    gamma: float,
    max_n: int | None = None,
    *,
    progress: bool = False,
    n_lambda: int | None = None,
    tol: float = 1e-6,
) -> GittinsTable:
    """Compute the Gittins indices of all states ``a, b >= 1``, ``a + b <= max_n``.

    Calibration over a uniform grid of ``n_lambda`` retirement rates in [0, 1]
    (:mod:`mabgrasp.bandits.gittins`); each rate is one backward sweep of the lattice rooted at
    ``(1, 1)`` down to diagonal ``max_n + H``. Build times are in
    ``docs/benchmarks.md`` ("Gittins tables", ``experiments/bench_gittins.py``).

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).
    max_n : int, optional
        Largest ``alpha + beta`` (>= 2). Default :func:`default_max_n`.
    progress : bool
        Show a tqdm progress bar over the rates.
    n_lambda : int, optional
        Grid size (>= 8). Default: the finest power of two in [4096, 16384]
        that fits the work budget (16384 up to ``gamma = 0.99, max_n = 1000``;
        4096 at ``gamma = 0.999, max_n = 300``).
    tol : float
        Sets the truncation depth as in :func:`gittins_index`.

    Returns
    -------
    GittinsTable
    """
    g = _check_gamma(gamma)
    max_n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    check_positive("tol", tol)
    H = _horizon(g, float(tol))
    R = max_n - 2  # deepest recorded lattice level (diagonal max_n)
    K = R + H
    if n_lambda is None:
        n_lambda = _default_n_lambda(K)
    n_lambda = check_int("n_lambda", n_lambda, 8)
    nrec = (R + 1) * (R + 2) // 2
    lams = np.linspace(0.0, 1.0, n_lambda)

    nt = max(1, min(nb.get_num_threads(), n_lambda))
    W = np.zeros((nt, K + 2))
    TP = np.zeros((nt, K + 2))
    Draw = np.zeros((nt, K + 2))
    Traw = np.zeros((nt, K + 2))
    lb2 = np.full((nt, 2, nrec), -1.0)
    kL = np.full((nt, nrec), -1, dtype=np.int32)
    kR = np.full((nt, nrec), -1, dtype=np.int32)
    DL = np.zeros((nt, nrec))
    DR = np.zeros((nt, nrec))

    # With a bar, about one block a second (at least 64), so its ETA shows early.
    est_s = n_lambda * 0.5 * K * K / _UPDATES_PER_S
    n_blocks = min(n_lambda, max(64, math.ceil(est_s))) if progress else 1
    edges = np.linspace(0, n_lambda, n_blocks + 1).astype(np.int64)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=n_lambda, desc=f"Gittins gamma={g:g}", unit="rate")
    try:
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            _calib_block(g, lams, int(lo), int(hi), K, R, W, TP, Draw, Traw, lb2, kL, DL, kR, DR)
            if bar is not None:
                bar.update(int(hi - lo))
    finally:
        if bar is not None:
            bar.close()

    lb_par = lb2.max(axis=0)  # (2, nrec): best tangent root on even / odd rates
    k_idx = np.arange(R + 1)
    level = np.repeat(k_idx, k_idx + 1)
    a_flat = np.arange(nrec) - level * (level + 1) // 2 + 1
    n_flat = level + 2
    p = a_flat / n_flat
    lb = np.maximum(lb_par.max(axis=0), p)
    half = np.maximum(lb_par.min(axis=0), p)

    # Chord upper bound between the last rate with D > 0 and the next one.
    t_sel = np.argmax(kL, axis=0)
    cols = np.arange(nrec)
    kl = kL[t_sel, cols]
    dl = DL[t_sel, cols]
    if np.any(kl < 0) or np.any(kl >= n_lambda - 1):
        raise GittinsError("calibration grid does not bracket every index")
    kr_m = np.where(kR >= 0, kR, np.iinfo(np.int32).max)
    t_r = np.argmin(kr_m, axis=0)
    kr = kr_m[t_r, cols]
    lam_r = lams[kl + 1]
    # A state not seen at the next rate had both children retired: D = p - lam.
    dr = np.where(kr == kl + 1, DR[t_r, cols], p - lam_r)
    lam_l = lams[kl]
    ub = lam_l + dl * (lam_r - lam_l) / (dl - dr)
    ub = np.maximum(ub, lb)
    if not np.all(np.isfinite(lb)):
        raise GittinsError("non-finite index in calibration")

    trunc = _truncation_check(g, max_n, H, float(tol))
    table = np.full((max_n, max_n), np.nan)
    table[a_flat, n_flat - a_flat] = lb
    return GittinsTable(
        gamma=g,
        max_n=max_n,
        table=table,
        error_bound=float(np.max(ub - lb)),
        error_estimate=float(np.max(lb - half)) + trunc,
        horizon=H,
        n_lambda=n_lambda,
    )


def _truncation_check(gamma: float, max_n: int, H: int, tol: float) -> float:
    """Largest index change on diagonal ``max_n`` when the depth ``H`` doubles."""
    a = np.array([0.5, 0.1, 0.9, 0.02, 0.98]) * max_n
    a = np.clip(np.round(a), 1, max_n - 1)
    b = max_n - a
    lo = np.empty(a.size)
    hi = np.empty(a.size)
    _newton_many(a, b, gamma, H, tol * 1e-3, lo)
    _newton_many(a, b, gamma, 2 * H, tol * 1e-3, hi)
    return float(np.max(np.abs(hi - lo)))
