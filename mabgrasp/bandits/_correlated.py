"""Numba kernels of the correlated Beta-Bernoulli model (Dex-Net 1.0's update).

The update (Mahler et al., ICRA 2016, Sec. V-B): a reward ``r`` on arm ``i``
adds ``r k(i, j)`` to ``alpha_j`` and ``(1 - r) k(i, j)`` to ``beta_j`` for
every arm ``j`` in ``i``'s neighbour row. The arm's own pulls stay in the
planner's :class:`~mabgrasp.bandits.posterior.BetaPosterior`; here only the
neighbours' evidence ``(ns_j, nf_j)`` (``j != i``) is kept, and the smoothed
parameters are

    ea_j = alpha_j + round(w_j ns_j),   eb_j = beta_j + round(w_j nf_j),
    w_j = min(1, cap / (ns_j + nf_j)),

so ``cap = inf`` is Dex-Net's model (``k(i, i) = 1``) and a finite ``cap``
bounds the neighbours' evidence at ``cap`` pseudo-counts: a prior that the
arm's own pulls overrule as they accumulate. The neighbours' part is rounded to
whole pseudo-counts (at most half a count off): the smoothed states are then
integers, which the grouped exact Thompson index of
:mod:`mabgrasp.bandits.thompson_index` handles in a few microseconds (fractional
states would each need a Beta draw of ~75 ns at every decision), and a state
changes only when a rounded count does.
"""

#: numba cache salt: 25479546fc1a0428 (tools/numba_salt.py)
from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba
import numpy as np

from mabgrasp.bandits._beta import _quantile
from mabgrasp.bandits.thompson_index import index_decide, index_start, resync_arms

if TYPE_CHECKING:
    from mabgrasp.bandits.thompson import ThompsonIndex

#: Rows of the packed state ``fs``: neighbours' successes and failures, then
#: the smoothed alpha and beta.
NS, NF, EA, EB = 0, 1, 2, 3


def new_state(n_arms: int) -> np.ndarray:
    """(4, K) float64: ``ns, nf`` zero, ``ea, eb`` NaN (filled by :func:`corr_rebuild`)."""
    fs = np.zeros((4, int(n_arms)))
    fs[EA:] = np.nan
    return fs


@numba.njit(inline="always", cache=True)
def _refresh(j, own_a, own_b, fs, cap):
    ns = fs[NS, j]
    nf = fs[NF, j]
    m = ns + nf
    w = 1.0 if m <= cap else cap / m
    fs[EA, j] = own_a[j] + math.floor(w * ns + 0.5)
    fs[EB, j] = own_b[j] + math.floor(w * nf + 0.5)


@numba.njit(cache=True)
def corr_update(indptr, indices, weights, own_a, own_b, fs, arms, rewards, cap):
    """Apply rewards on ``arms`` through the neighbour rows (in place).

    Parameters
    ----------
    indptr, indices, weights : CSR rows (:class:`~mabgrasp.bandits.similarity.NeighbourLists`)
    own_a, own_b : (K,) float64
        The arms' own posterior (already updated with these rewards).
    fs : (4, K) float64
        ``ns, nf, ea, eb`` (updated).
    arms : (n,) int64
    rewards : (n,) uint8 or float
    cap : float
        Cap on the neighbours' pseudo-counts (``inf``: Dex-Net's model).
    """
    for p in range(arms.shape[0]):
        corr_pull(indptr, indices, weights, own_a, own_b, fs, arms[p], rewards[p], cap)


@numba.njit(inline="always", cache=True)
def corr_pull(indptr, indices, weights, own_a, own_b, fs, i, r, cap):
    """Apply reward ``r`` of arm ``i`` through its neighbour row (in place): the
    one correlated update, of :func:`corr_update` and of the fused loops alike.
    Arguments as in :func:`corr_update`, for one pull."""
    rf = float(r)
    for t in range(indptr[i], indptr[i + 1]):
        j = indices[t]
        # The arm's own reward is in own_a, own_b already (k(i, i) = 1).
        if j != i:
            w = float(weights[t])
            fs[NS, j] += rf * w
            fs[NF, j] += (1.0 - rf) * w
        _refresh(j, own_a, own_b, fs, cap)


@numba.njit(cache=True)
def corr_rebuild(own_a, own_b, fs, cap):
    """Recompute every smoothed parameter from the counts (a reset or restore)."""
    for j in range(fs.shape[1]):
        _refresh(j, own_a, own_b, fs, cap)


@numba.njit(cache=True)
def lower_bound_best(ea, eb, tail, order):
    """Arm with the highest lower ``tail`` quantile of Beta(ea, eb).

    ``order`` lists the arms by decreasing mean; a lower bound never exceeds
    the mean, so the scan stops at the first mean below the best bound found.

    Returns
    -------
    (arm, its lower bound)
    """
    best, arg = -1.0, order[0]
    for t in range(order.shape[0]):
        i = order[t]
        m = ea[i] / (ea[i] + eb[i])
        if m <= best:
            break
        # P(p < x) = tail  <=>  P(1 - p > 1 - x) = tail, and 1 - p ~ Beta(b, a).
        lo = 1.0 - _quantile(eb[i], ea[i], tail, 0.0, 1.0, 1.0 - m)[0]
        if lo > best:
            best, arg = lo, i
    return arg, best


class CorrelatedIndex(NamedTuple):
    """The fused state of the correlated policies
    (:class:`~mabgrasp.bandits.correlated.CorrelatedThompson`): the Thompson
    index over the smoothed states, the neighbour rows, the packed counts
    ``(4, K)`` (``ns, nf, ea, eb``) and the cap. Here, beside its numba form,
    so that the fused loops' disk cache, which names it, loads light."""

    index: ThompsonIndex  # type: ignore[assignment]  # a field, shadowing tuple.index
    indptr: np.ndarray
    indices: np.ndarray
    weights: np.ndarray
    cfs: np.ndarray
    cap: float
    #: Views of ``cfs``'s rows ``ea`` and ``eb``, the states decided on.
    ea: np.ndarray
    eb: np.ndarray


# -- the fused form (:mod:`mabgrasp.bandits.fused_form`) on a
# :class:`~mabgrasp.bandits._correlated.CorrelatedIndex`: Thompson's index over
# the smoothed states ``(ea, eb)``, the state first.
@numba.njit(inline="always", cache=True)
def corr_start(state, key, alpha, beta):
    """Bring the index in line with the smoothed states; the stream seed of ``key``."""
    return index_start(state.index, key, state.ea, state.eb)


@numba.njit(inline="always", cache=True)
def corr_decide(state, seed, n, alpha, beta):
    """One Thompson (or top-two) decision on the smoothed states: ``(arm, next n)``."""
    return index_decide(state.index, seed, n, state.ea, state.eb)


@numba.njit(inline="always", cache=True)
def corr_fused_update(state, arm, r, alpha, beta):
    """:func:`corr_pull` (the Python path's update), then re-file the arms of
    the row whose smoothed state moved (the Python path re-files them at its
    next decision, in the same order)."""
    corr_pull(state.indptr, state.indices, state.weights, alpha, beta, state.cfs, arm, r, state.cap)
    resync_arms(
        state.index, state.ea, state.eb, state.indices, state.indptr[arm], state.indptr[arm + 1]
    )
