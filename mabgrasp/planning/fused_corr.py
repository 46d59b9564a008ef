"""Fused planning loops for the correlated policies (``thompson-corr``,
``ttts-corr``, ``dexnet``): as :mod:`mabgrasp.planning.fused`, with the Thompson
decision on the kernel-smoothed posterior and, after each reward, the
correlated update through the pulled arm's neighbour row.

The call signatures are those of :func:`mabgrasp.planning.fused.run_cached` and
:func:`~mabgrasp.planning.fused.run_live`, the last argument being the policy's
``fused_state`` (a :class:`~mabgrasp.bandits.correlated.CorrelatedIndex`), so
the planner calls either pair alike. With one decision per stretch the run is
the Python loop's, pull for pull (tested).
"""

from __future__ import annotations

import numba
import numpy as np

from mabgrasp.bandits._correlated import EA, EB, NF, NS, _refresh
from mabgrasp.bandits.thompson_index import _CA, _CB, _SCRATCH, _index_arm, decide, start
from mabgrasp.planar.quality.reward import evaluate_one
from mabgrasp.planning.fused import count_pull


@numba.njit(cache=True)
def _apply_corr(arm, r, step, alpha, beta, counts, out_arms, out_rewards, state):
    """Count pull ``step``, spread it over the arm's row, re-index what moved."""
    count_pull(arm, r, step, alpha, beta, counts, out_arms, out_rewards)
    rf = float(r)
    cfs, cap = state.cfs, state.cap
    indices, weights = state.indices, state.weights
    ea, eb = cfs[EA], cfs[EB]
    index = state.index
    ca, cb = index.fs[_CA], index.fs[_CB]
    moved = index.ist[_SCRATCH]
    n_moved = 0
    for t in range(state.indptr[arm], state.indptr[arm + 1]):
        j = indices[t]
        if j != arm:
            w = float(weights[t])
            cfs[NS, j] += rf * w
            cfs[NF, j] += (1.0 - rf) * w
        _refresh(j, alpha, beta, cfs, cap)
        if ea[j] != ca[j] or eb[j] != cb[j]:
            # Insertion in arm order (rows are short; usually 0-3 move).
            q = n_moved
            while q > 0 and moved[q - 1] > j:
                moved[q] = moved[q - 1]
                q -= 1
            moved[q] = j
            n_moved += 1
    # Re-file the arms whose (rounded) state moved, in arm order as select()'s
    # full compare of the (K,) arrays would (only this row changed since the
    # last decision), so the index, and with it the draws, are the Python loop's.
    for q in range(n_moved):
        j = moved[q]
        _index_arm(j, ea[j], eb[j], index.fs, index.ist, index.gs)


@numba.njit(cache=True)
def run_cached(key, alpha, beta, counts, cache, base, avail, out_arms, out_rewards, state):
    """:func:`mabgrasp.planning.fused.run_cached` on the smoothed posterior.

    Parameters
    ----------
    state : CorrelatedIndex
        The policy's index over ``(ea, eb)``, neighbour rows, counts and cap
        (:class:`~mabgrasp.bandits.correlated.CorrelatedIndex`; updated).
    The rest as in :func:`mabgrasp.planning.fused.run_cached`.
    """
    ea = state.cfs[EA]
    eb = state.cfs[EB]
    seed = start(key, ea, eb, state.index)
    # An int64, not the literal 0, as in mabgrasp.planning.fused: one compiled decision chain.
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = decide(seed, n, ea, eb, state.index)
        j = counts[arm] - base[arm]
        if j >= avail[arm]:
            return step, arm
        _apply_corr(arm, cache[arm, j], step, alpha, beta, counts, out_arms, out_rewards, state)
    return out_arms.shape[0], -1


@numba.njit(cache=True)
def run_live(key, alpha, beta, counts, grids, have, kern, ids, out_arms, out_rewards, state):
    """:func:`mabgrasp.planning.fused.run_live` on the smoothed posterior (``state`` as
    in :func:`run_cached` here)."""
    ea = state.cfs[EA]
    eb = state.cfs[EB]
    seed = start(key, ea, eb, state.index)
    # An int64, not the literal 0, as in mabgrasp.planning.fused: one compiled decision chain.
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = decide(seed, n, ea, eb, state.index)
        j = counts[arm]
        if j >= have.shape[0] or not have[j]:
            return step, arm
        r = evaluate_one(grids[j], ids[arm], j, kern)
        _apply_corr(arm, r, step, alpha, beta, counts, out_arms, out_rewards, state)
    return out_arms.shape[0], -1
