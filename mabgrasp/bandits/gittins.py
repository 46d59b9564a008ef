r"""Gittins indices of Beta–Bernoulli arms, computed by mabgrasp itself.

An arm whose success probability has the posterior ``Beta(alpha, beta)`` and whose
rewards are discounted by ``gamma`` per pull has the Gittins index (Gittins 1979)

.. math::

    G(\alpha, \beta) = \sup_{\tau \ge 1}
        \frac{E[\sum_{t<\tau} \gamma^t r_t]}{E[\sum_{t<\tau} \gamma^t]},

the constant per-pull reward of a standard arm that makes one indifferent between
the two arms (calibration; Gittins, Glazebrook & Weber 2011; Chakravorty &
Mahajan 2014 survey how to compute it). Indices are on the reward scale, so
``G`` lies in ``[alpha / (alpha + beta), 1)``.

Algorithm (calibration over a grid of retirement rates)
--------------------------------------------------------
For a retirement rate ``lam`` and a lattice state ``x = (a, b)`` with
``p = a / (a + b)`` let

``D(x) = (p - lam) + gamma * (p * W(a+1, b) + (1 - p) * W(a, b+1))``, ``W = max(0, D)``

``T(x) = 1 + gamma * (p * T+(a+1, b) + (1 - p) * T+(a, b+1))``, ``T+ = T if D > 0 else 0``

by backward induction over the diagonals ``n = a + b``, from a truncation depth
at which learning is switched off (``D = (p - lam) / (1 - gamma)``,
``T = 1 / (1 - gamma)``: commit to the arm for ever or retire). ``D`` is the
advantage of pulling at least once over retiring; it is a maximum of functions
``R_pi - lam * T_pi`` over policies, hence convex and decreasing in ``lam`` with
slope ``-T``, and ``G(x)`` is its root. Two consequences:

* for every grid rate, ``lam + D / T`` is a certified **lower** bound on ``G``
  (the tangent of a convex function lies below it). It is exact when the optimal
  continuation policies at ``lam`` and at ``G`` coincide, and the best of them is
  attained at one of the two grid rates that bracket ``G``;
* the chord between those two rates gives a certified **upper** bound (on the
  index of the truncated problem).

One sweep over the lattice evaluates every state at once for one rate, so a
grid of ``n_lambda`` uniformly spaced rates costs ``n_lambda`` sweeps. States
whose children both retire are skipped (``D = p - lam`` there), which halves
the work on average. The sweeps run in parallel over rates (numba ``prange``).

Accuracy
--------
* The truncated problem only restricts the policies, so the tabulated index is
  also a lower bound on the exact index. The truncation depth is ``n + H`` for a
  state on diagonal ``n`` with ``gamma**H`` about ``2000 * tol``; doubling ``H``
  moves indices by less than ``1e-6`` for ``gamma <= 0.999`` (checked by the
  tests and ``experiments/bench_gittins.py``; :attr:`GittinsTable.error_estimate`
  includes this check at probe states).
* The tangent bound converges roughly like ``h**3`` in the grid spacing ``h``
  (measured: 8-10x smaller error per halving of ``h``); its error
  is estimated a posteriori by comparing with the half grid (every other rate).
  The chord bound is only first order in ``h`` because the indices of a state's
  descendants cluster just above its own (e.g. ``(a, 1)`` for large ``a``), so
  :attr:`GittinsTable.error_bound` is a rigorous but pessimistic figure.

Large discount factors
----------------------
The work grows like ``n_lambda * (max_n + H)**2`` with ``H ~ 1 / (1 - gamma)``.
For ``gamma <= 0.99`` the table covers ``alpha + beta <= 1000``. Above 0.99 the
exact region shrinks (:func:`default_max_n`: 300 at ``gamma = 0.999``) and
:meth:`GittinsTable.index` uses the Brezzi & Lai (2002) closed form beyond it;
the benchmark reports the deviation of that approximation at the boundary.
:func:`gittins_index` computes single states exactly for any ``gamma``, at a
cost of ``O(H**2)`` per state.

References
----------
J. C. Gittins (1979). Bandit processes and dynamic allocation indices. JRSS B 41.
J. C. Gittins, K. Glazebrook, R. Weber (2011). Multi-armed Bandit Allocation
Indices, 2nd ed., Wiley (calibration, ch. 8; Bernoulli/Beta tables).
M. Brezzi, T. L. Lai (2002). Optimal learning and experimentation in bandit
problems. J. Economic Dynamics & Control 27, 87-108.
J. Chakravorty, A. Mahajan (2014). Multi-armed bandits, Gittins index, and its
calculation. In Methods and Applications of Statistics in Clinical Trials,
vol. 2, Wiley (calibration / retirement-option formulation).
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numba as nb
import numpy as np

from mabgrasp.errors import ConfigError, GittinsError, check_int, check_positive

__all__ = (
    "ALGORITHM_VERSION",
    "GittinsTable",
    "brezzi_lai_index",
    "build_table",
    "default_cache_dir",
    "default_max_n",
    "gittins_index",
    "load_table",
)

#: Bump whenever a change alters tabulated values, so stale cache files are ignored.
ALGORITHM_VERSION = 1

# fastmath without "nnan"/"ninf": the kernels compare against sentinels and must
# keep IEEE semantics there; reassociation and contraction are what speed them up.
_FASTMATH_FLAGS = ("nsz", "arcp", "contract", "afn", "reassoc")

# gamma**H at the truncation depth for the default tolerance (see _horizon).
_TOL_TO_TAIL = 2000.0


# --------------------------------------------------------------------------- checks


def _check_gamma(gamma: float) -> float:
    if isinstance(gamma, bool):
        raise ConfigError(f"gamma must be a number in (0, 1), got {gamma!r}")
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise ConfigError(f"gamma must be a number in (0, 1), got {gamma!r}") from None
    if not (math.isfinite(g) and 0.0 < g < 1.0):
        raise ConfigError(f"gamma must lie in the open interval (0, 1), got {gamma!r}")
    return g


def _check_params(name: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{name} must be a positive real number or array, got {value!r}"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if not np.all(arr > 0):
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return arr


def _check_max_n(max_n: object) -> int:
    return check_int("max_n", max_n, 2)


def _horizon(gamma: float, tol: float) -> int:
    """Extra lattice depth ``H`` below the deepest state of interest.

    Learning is switched off ``H`` pulls ahead, where the discount weight is
    ``gamma**H ~ 2000 * tol``. Measured for gamma in [0.9, 0.999]: the index
    then moves by at most about ``5e-5 * gamma**H`` (``~ tol / 10``) when ``H``
    is doubled.
    """
    tail = min(0.5, _TOL_TO_TAIL * tol)
    return int(math.ceil(math.log(tail) / math.log(gamma))) + 16


def default_max_n(gamma: float) -> int:
    """Largest ``alpha + beta`` tabulated exactly by :func:`load_table` by default.

    1000 for ``gamma <= 0.99``; 300 for ``0.99 < gamma <= 0.999``; 100 up to
    0.9995 and 20 beyond. The truncation depth ``H`` grows like
    ``1 / (1 - gamma)`` and a build costs ``n_lambda * (max_n + H)**2 / 2``
    lattice updates, so at ``gamma = 0.999`` (``H = 6228``) a 300 table already
    takes ~40 s on two cores, and builds above 0.9995 take minutes (growing like
    ``(1 - gamma)**-2``). :meth:`GittinsTable.index` uses the Brezzi–Lai
    approximation outside the region; :func:`gittins_index` serves single
    states exactly for any ``gamma``.

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    int
        The default ``max_n``.
    """
    g = _check_gamma(gamma)
    if g <= 0.99:
        return 1000
    if g <= 0.999:
        return 300
    if g <= 0.9995:
        return 100
    return 20


# Lattice updates one build may spend by default: ~40 s on two cores.
_WORK_BUDGET = 9e10


def _rates_affordable(K: int) -> float:
    return _WORK_BUDGET / (0.5 * K * K)


def _default_n_lambda(K: int) -> int:
    """Grid size for a lattice of depth ``K``: the finest power of two in
    [4096, 16384] within the work budget (4096 even beyond it, for accuracy).

    Measured at gamma = 0.99: max error 7e-6 / 5e-7 / 1e-7 with 2048 / 4096 /
    8192 rates for max_n = 30, and 1.5e-6 / 2.2e-7 with 8192 / 16384 for
    max_n = 1000 (deep states have small exploration bonuses and need a finer
    grid).
    """
    r = _rates_affordable(K)
    return int(min(16384, max(4096, 2 ** math.floor(math.log2(max(r, 1.0))))))


# --------------------------------------------------------------------------- kernels


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS), inline="always")
def _row(base, nk, gamma, lam, m, W, TP):
    """Update ``m`` states of one diagonal in place.

    ``W``/``TP`` are views starting at the first state to update, whose
    success probability is ``base * nk``. State ``i`` reads its children ``i``
    (failure) and ``i + 1`` (success) on the previous diagonal before slot ``i``
    is overwritten, so one buffer suffices. The loop runs from 0 over views
    because LLVM generated code ~5x slower for a loop with a variable start.
    """
    for i in range(m):
        p = (base + i) * nk
        w0 = W[i]
        w1 = W[i + 1]
        t0 = TP[i]
        t1 = TP[i + 1]
        d = p * (1.0 + gamma * (w1 - w0)) + (gamma * w0 - lam)
        t = 1.0 + gamma * (t0 + p * (t1 - t0))
        pos = d > 0.0
        W[i] = d if pos else 0.0
        TP[i] = t if pos else 0.0


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS), inline="always")
def _row_keep(base, nk, gamma, lam, m, W, TP, Draw, Traw):
    """:func:`_row` that also keeps the raw ``D`` and ``T`` (``Draw``, ``Traw``)."""
    for i in range(m):
        p = (base + i) * nk
        w0 = W[i]
        w1 = W[i + 1]
        t0 = TP[i]
        t1 = TP[i + 1]
        d = p * (1.0 + gamma * (w1 - w0)) + (gamma * w0 - lam)
        t = 1.0 + gamma * (t0 + p * (t1 - t0))
        pos = d > 0.0
        W[i] = d if pos else 0.0
        TP[i] = t if pos else 0.0
        Draw[i] = d
        Traw[i] = t


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _terminal(a0, n0, gamma, lam, K, W, TP):
    """Fill diagonal K with the no-more-learning values; return the first index
    with ``D > 0`` (``K + 1`` if none)."""
    inv = 1.0 / (1.0 - gamma)
    nk = 1.0 / (n0 + K)
    start = K + 1
    for i in range(K + 1):
        d = ((a0 + i) * nk - lam) * inv
        if d > 0.0:
            W[i] = d
            TP[i] = inv
            if start > K:
                start = i
        else:
            W[i] = 0.0
            TP[i] = 0.0
    W[K + 1] = 0.0
    TP[K + 1] = 0.0
    return start


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _first_positive(W, s0, k):
    for i in range(s0, k + 1):
        if W[i] > 0.0:
            return i
    return k + 1


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _root_dt(a0, b0, gamma, lam, K, W, TP, Draw, Traw):
    """``(D, T)`` at the root of the lattice ``(a0 + i, b0 + j)``, ``i + j <= K``."""
    n0 = a0 + b0
    start = _terminal(a0, n0, gamma, lam, K, W, TP)
    for k in range(K - 1, 0, -1):
        s0 = max(start - 1, 0)
        _row(a0 + s0, 1.0 / (n0 + k), gamma, lam, k + 1 - s0, W[s0:], TP[s0:])
        start = _first_positive(W, s0, k)
    if start > 1:
        # Both children retire, so D = p - lam and one pull is all there is.
        return a0 / n0 - lam, 1.0
    _row_keep(a0, 1.0 / n0, gamma, lam, 1, W, TP, Draw, Traw)
    return Draw[0], Traw[0]


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _newton_index(a0, b0, gamma, K, step_tol):
    """Gittins index of the lattice root by Newton's method on ``D(lam)``.

    Each step jumps to the root of the tangent, a lower bound, so the iterates
    increase monotonically to ``G``; ``D`` is piecewise linear, hence the
    iteration ends after finitely many steps.
    """
    W = np.empty(K + 2)
    TP = np.empty(K + 2)
    Draw = np.empty(K + 2)
    Traw = np.empty(K + 2)
    lam = a0 / (a0 + b0)
    for _ in range(200):
        d, t = _root_dt(a0, b0, gamma, lam, K, W, TP, Draw, Traw)
        step = d / t
        if step <= step_tol:
            if step > 0.0:
                lam += step
            break
        lam += step
    return lam


@nb.njit(cache=True, parallel=True)
def _newton_many(a0, b0, gamma, K, step_tol, out):
    for j in nb.prange(a0.shape[0]):
        out[j] = _newton_index(a0[j], b0[j], gamma, K, step_tol)


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _calib_one(gamma, lams, g, K, R, W, TP, Draw, Traw, lb2, kL, DL, kR, DR):
    """One sweep of the (1, 1)-rooted lattice at rate ``lams[g]``; update the
    bracket records of the states on diagonals ``2 .. R + 2``."""
    lam = lams[g]
    # Two rates ahead, so that the half grid (one parity) is bracketed as well.
    lam_next = lams[g + 2] if g + 2 < lams.shape[0] else 2.0
    par = g & 1
    start = _terminal(1.0, 2.0, gamma, lam, K, W, TP)
    for k in range(K - 1, -1, -1):
        s0 = max(start - 1, 0)
        nk = 1.0 / (2.0 + k)
        if k > R:
            _row(1.0 + s0, nk, gamma, lam, k + 1 - s0, W[s0:], TP[s0:])
        else:
            _row_keep(1.0 + s0, nk, gamma, lam, k + 1 - s0, W[s0:], TP[s0:], Draw[s0:], Traw[s0:])
            # Only the grid rates that bracket G(x) matter (the tangent error
            # grows monotonically away from G), and G >= p, so states with
            # p > lam_next can wait for a later rate.
            i_hi = min(k, int(lam_next * (2.0 + k)))
            off = k * (k + 1) // 2
            for i in range(s0, i_hi + 1):
                j = off + i
                d = Draw[i]
                c = lam + d / Traw[i]
                if c > lb2[par, j]:
                    lb2[par, j] = c
                if d > 0.0:
                    kL[j] = g
                    DL[j] = d
                elif kR[j] < 0:
                    kR[j] = g
                    DR[j] = d
        start = _first_positive(W, s0, k)


@nb.njit(cache=True, parallel=True)
def _calib_block(gamma, lams, lo, hi, K, R, W, TP, Draw, Traw, lb2, kL, DL, kR, DR):
    # Rates are dealt round-robin so that each worker sees increasing rates
    # (the bracket records rely on it) and the work, which shrinks with lam,
    # stays balanced.
    nt = W.shape[0]
    for t in nb.prange(nt):
        for g in range(lo + t, hi, nt):
            _calib_one(
                gamma,
                lams,
                g,
                K,
                R,
                W[t],
                TP[t],
                Draw[t],
                Traw[t],
                lb2[t],
                kL[t],
                DL[t],
                kR[t],
                DR[t],
            )


# --------------------------------------------------------------------------- approximations


@nb.njit(inline="always", cache=True)
def _bl_psi(s):
    """Brezzi & Lai's piecewise fit to the Brownian optimal-stopping boundary."""
    if s <= 0.2:
        return math.sqrt(s / 2.0)
    if s <= 1.0:
        return 0.49 - 0.11 / math.sqrt(s)
    if s <= 5.0:
        return 0.63 - 0.26 / math.sqrt(s)
    if s <= 15.0:
        return 0.77 - 0.58 / math.sqrt(s)
    return math.sqrt(2.0 * math.log(s) - math.log(math.log(s)) - math.log(16.0 * math.pi))


@nb.vectorize(["f8(f8, f8, f8)"], cache=True)
def _bl_index(a, b, gamma):
    """Unchecked Brezzi–Lai index of one state (see :func:`brezzi_lai_index`)."""
    n = a + b
    mu = a / n
    v = mu * (1.0 - mu) / (n + 1.0)
    s = 1.0 / ((n + 1.0) * -math.log(gamma))
    return min(max(mu + math.sqrt(v) * _bl_psi(s), mu), 1.0)


def brezzi_lai_index(
    alpha: np.ndarray | float, beta: np.ndarray | float, gamma: float
) -> np.ndarray:
    """Brezzi & Lai (2002) closed-form approximation of the Gittins index.

    With the Beta posterior's mean ``mu = alpha / n``, ``n = alpha + beta``, its
    variance ``v = mu (1 - mu) / (n + 1)`` and the variance ``mu (1 - mu)`` of one
    Bernoulli observation, the index is approximated by
    ``mu + sqrt(v) * psi(v / (c * mu (1 - mu)))`` with ``c = -log(gamma)``, i.e.
    ``psi(1 / ((n + 1) c))``, where ``psi`` is their piecewise fit to the
    Brownian optimal-stopping boundary. The result is clipped to ``[mu, 1]``,
    the range of true indices (it can exceed 1 for small ``n`` and
    ``gamma -> 1``). Accuracy is a few 1e-3 at small ``n`` and improves with ``n``.

    Parameters
    ----------
    alpha, beta : float or array_like, broadcastable
        Positive Beta parameters.
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    numpy.ndarray, broadcast shape of ``alpha`` and ``beta``
        Approximate indices.
    """
    g = _check_gamma(gamma)
    a = _check_params("alpha", alpha)
    b = _check_params("beta", beta)
    a, b = np.broadcast_arrays(a, b)
    return np.asarray(_bl_index(a, b, g), dtype=np.float64)


# --------------------------------------------------------------------------- exact indices


def gittins_index(
    alpha: np.ndarray | float, beta: np.ndarray | float, gamma: float, *, tol: float = 1e-6
) -> float | np.ndarray:
    """Gittins index of a Bernoulli arm with posterior ``Beta(alpha, beta)``.

    Runs the calibration recursion of the module docstring on the lattice
    ``(alpha + i, beta + j)`` rooted at the state, to depth ``H`` with
    ``gamma**H ~ 2000 tol``, and solves ``D(lam) = 0`` by Newton's method (from
    the posterior mean; every iterate is a lower bound). The result is accurate to
    about ``tol / 10`` and never above the exact index. The cost is ``O(H**2)``
    per distinct state: about 1 ms at ``gamma = 0.99``, 0.2 s at ``0.999``.
    Arrays are evaluated in parallel.

    Parameters
    ----------
    alpha, beta : float or array_like, broadcastable
        Positive, finite (not necessarily integer) Beta parameters.
    gamma : float
        Discount factor in (0, 1).
    tol : float
        Target absolute accuracy (> 0).

    Returns
    -------
    float or numpy.ndarray
        A float for scalar inputs, else an array of the broadcast shape.

    Raises
    ------
    ConfigError
        If ``gamma`` is not in (0, 1), ``alpha`` or ``beta`` is not finite and
        positive, or ``tol`` is not positive.
    """
    g = _check_gamma(gamma)
    check_positive("tol", tol)
    a = _check_params("alpha", alpha)
    b = _check_params("beta", beta)
    scalar = a.ndim == 0 and b.ndim == 0
    a, b = np.broadcast_arrays(a, b)
    pairs = np.stack([a.ravel(), b.ravel()], axis=1)
    uniq, inverse = np.unique(pairs, axis=0, return_inverse=True)
    out = np.empty(uniq.shape[0])
    K = _horizon(g, float(tol))
    _newton_many(
        np.ascontiguousarray(uniq[:, 0]),
        np.ascontiguousarray(uniq[:, 1]),
        g,
        K,
        float(tol) * 1e-3,
        out,
    )
    res = out[inverse.ravel()].reshape(a.shape)
    return float(res) if scalar else res


# --------------------------------------------------------------------------- tables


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
    (module docstring); each rate is one backward sweep of the lattice rooted at
    ``(1, 1)`` down to diagonal ``max_n + H``. Measured on two cores:
    ``gamma = 0.99, max_n = 1000`` in well under a minute (see
    ``experiments/bench_gittins.py``).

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


# --------------------------------------------------------------------------- cache


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/mabgrasp/gittins``, or ``~/.cache/mabgrasp/gittins``.

    A relative ``XDG_CACHE_HOME`` is ignored, as the XDG base-directory
    specification asks.
    """
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "mabgrasp" / "gittins"


def _cache_path(cache_dir: Path, gamma: float, max_n: int) -> Path:
    # repr() of a float round-trips exactly, so distinct gammas never share a file.
    return cache_dir / f"gittins-v{ALGORITHM_VERSION}-gamma{gamma!r}-n{max_n}.npz"


def _save(path: Path, tab: GittinsTable) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # Temp file in the same directory + os.replace: readers see either the old
    # file or the complete new one, never a partial write.
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(
                fh,
                version=np.int64(tab.version),
                gamma=np.float64(tab.gamma),
                max_n=np.int64(tab.max_n),
                table=tab.table,
                error_bound=np.float64(tab.error_bound),
                error_estimate=np.float64(tab.error_estimate),
                horizon=np.int64(tab.horizon),
                n_lambda=np.int64(tab.n_lambda),
            )
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _load(path: Path, gamma: float, max_n: int) -> GittinsTable:
    try:
        with np.load(path, allow_pickle=False) as z:
            version = int(z["version"])
            g = float(z["gamma"])
            n = int(z["max_n"])
            table = np.array(z["table"], dtype=np.float64)
            eb = float(z["error_bound"])
            ee = float(z["error_estimate"])
            horizon = int(z["horizon"])
            n_lambda = int(z["n_lambda"])
    except Exception as exc:  # zip, key and value errors all mean "unusable"
        raise GittinsError(f"unreadable Gittins table {path}: {exc}") from exc
    if version != ALGORITHM_VERSION or g != gamma or n != max_n:
        raise GittinsError(f"Gittins table {path} is for other parameters")
    if table.shape != (max_n, max_n):
        raise GittinsError(f"Gittins table {path} has shape {table.shape}")
    a, b = np.meshgrid(np.arange(max_n), np.arange(max_n), indexing="ij")
    valid = (a >= 1) & (b >= 1) & (a + b <= max_n)
    vals = table[valid]
    if not (np.all(np.isfinite(vals)) and np.all((vals > 0) & (vals < 1))):
        raise GittinsError(f"Gittins table {path} holds invalid values")
    return GittinsTable(
        gamma=g,
        max_n=n,
        table=table,
        error_bound=eb,
        error_estimate=ee,
        horizon=horizon,
        n_lambda=n_lambda,
    )


#: Lattice updates a second of a table build on two vCPUs, from the measured
#: builds (gamma 0.999, max_n 300: 74 s; gamma 0.99, max_n 1000: 28-35 s).
_UPDATES_PER_S = 1.2e9

#: Builds estimated to take longer than this show a progress bar by default.
SLOW_BUILD_S = 3.0


def build_seconds(gamma: float, max_n: int | None = None, *, tol: float = 1e-6) -> float:
    """Rough wall time of :func:`build_table` on two vCPUs, in seconds.

    A build costs ``n_lambda * (max_n + H)**2 / 2`` lattice updates (``H`` from
    :func:`_horizon`); the rate is the measured one. Good to a factor of ~2
    (machine load), enough to warn before minutes of silence.

    Parameters
    ----------
    gamma : float
    max_n : int, optional
        Default :func:`default_max_n`.
    tol : float
    """
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    k = n - 2 + _horizon(g, float(tol))
    return _default_n_lambda(k) * 0.5 * k * k / _UPDATES_PER_S


def is_cached(gamma: float, max_n: int | None = None,
              cache_dir: str | os.PathLike[str] | None = None) -> bool:
    """Whether :func:`load_table` finds a cached file (it does not check its contents)."""
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    cdir = default_cache_dir() if cache_dir is None else Path(cache_dir)
    return _cache_path(cdir, g, n).exists()


def build_notice(gamma: float, max_n: int | None = None,
                 cache_dir: str | os.PathLike[str] | None = None) -> str | None:
    """A one-line warning when the table for ``gamma`` is not cached and its
    build will take longer than :data:`SLOW_BUILD_S`; None otherwise."""
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    if is_cached(g, n, cache_dir):
        return None
    t = build_seconds(g, n)
    if t <= SLOW_BUILD_S:
        return None
    when = f"~{t:.0f} s" if t < 120 else f"~{t / 60:.0f} min" if t < 7200 \
        else f"~{t / 3600:.0f} h"
    return (f"building the Gittins table for gamma {g:g} (alpha + beta <= {n}) takes {when} "
            "on two cores, once (then cached); a smaller gamma is much faster")


def load_table(
    gamma: float,
    max_n: int | None = None,
    *,
    cache_dir: str | os.PathLike[str] | None = None,
    build: bool = True,
    progress: bool | None = None,
) -> GittinsTable:
    """Load the table for ``gamma`` from the disk cache, building it if needed.

    Files are ``.npz`` named after the algorithm version, ``gamma`` and
    ``max_n``. A missing, unreadable or inconsistent file is rebuilt and
    replaced atomically (temporary file in the same directory, then
    ``os.replace``); if the cache cannot be written, a warning is issued and
    the freshly built table is returned anyway.

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).
    max_n : int, optional
        Largest ``alpha + beta``; default :func:`default_max_n`.
    cache_dir : path-like, optional
        Cache directory; default :func:`default_cache_dir`.
    build : bool
        Build (and cache) the table when no usable file exists. If False, raise.
    progress : bool, optional
        Show a tqdm progress bar (with its ETA) while building; by default when
        the build is estimated to take more than :data:`SLOW_BUILD_S` seconds
        (:func:`build_seconds`).

    Returns
    -------
    GittinsTable

    Raises
    ------
    GittinsError
        If no usable cached table exists and ``build`` is False.
    """
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    cdir = default_cache_dir() if cache_dir is None else Path(cache_dir)
    path = _cache_path(cdir, g, n)
    if path.exists():
        try:
            return _load(path, g, n)
        except GittinsError:
            if not build:
                raise
    elif not build:
        raise GittinsError(f"no cached Gittins table {path} and build=False")
    if progress is None:
        progress = build_seconds(g, n) > SLOW_BUILD_S
    tab = build_table(g, n, progress=bool(progress))
    try:
        _save(path, tab)
    except OSError as exc:
        # A read-only or full cache must not make the table unusable.
        warnings.warn(f"could not cache the Gittins table at {path}: {exc}", stacklevel=2)
    return tab
