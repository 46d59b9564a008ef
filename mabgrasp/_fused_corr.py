"""Fused planning loops for the correlated policies (``thompson-corr``,
``ttts-corr``, ``dexnet``): as :mod:`mabgrasp._fused`, with the Thompson
decision on the kernel-smoothed posterior and, after each reward, the
correlated update through the pulled arm's neighbour row.

The call signatures are those of :func:`mabgrasp._fused.run_cached` and
:func:`~mabgrasp._fused.run_live` followed by the correlated state (the
policy's ``fused_state``), so the planner calls either pair alike. The
result is the Python loop's, pull for pull (tested).
"""

from __future__ import annotations

import numba

from mabgrasp.bandits._correlated import EA, EB, NF, NS, _refresh
from mabgrasp.bandits._draws import _seed
from mabgrasp.bandits._thompson import _decide, _index_arm, _sync
from mabgrasp.quality.contacts import evaluate_one


@numba.njit(inline="always", cache=True)
def _reindex(j, cfs, fs, ist, gs):
    # The index re-files an arm only when its (rounded) state moved.
    if cfs[EA, j] != fs[0, j] or cfs[EB, j] != fs[1, j]:
        _index_arm(j, cfs[EA, j], cfs[EB, j], fs, ist, gs)


@numba.njit(cache=True)
def _apply_corr(arm, r, step, alpha, beta, counts, out_arms, out_rewards, fs, ist, gs, indptr,
                indices, weights, cfs, cap):
    """Count pull ``step``, spread it over the arm's row, re-index what moved."""
    alpha[arm] += r
    beta[arm] += 1 - r
    counts[arm] += 1
    out_arms[step] = arm
    out_rewards[step] = r
    rf = float(r)
    for t in range(indptr[arm] + 1, indptr[arm + 1]):
        j = indices[t]
        w = float(weights[t])
        cfs[NS, j] += rf * w
        cfs[NF, j] += (1.0 - rf) * w
        _refresh(j, alpha, beta, cfs, cap)
        _reindex(j, cfs, fs, ist, gs)
    _refresh(arm, alpha, beta, cfs, cap)
    _reindex(arm, cfs, fs, ist, gs)


@numba.njit(cache=True)
def run_cached(key, alpha, beta, counts, cache, base, avail, out_arms, out_rewards, fs, ist, gs,
               ladder, delta, leader_prob, max_tries, indptr, indices, weights, cfs, cap):
    """:func:`mabgrasp._fused.run_cached` on the smoothed posterior.

    Parameters
    ----------
    indptr, indices, weights : CSR neighbour rows
    cfs : (4, K) float64
        ``ns, nf, ea, eb`` of :mod:`mabgrasp.bandits._correlated` (updated).
    cap : float
    The rest as in :func:`mabgrasp._fused.run_cached`; the index ``fs, ist, gs``
    is over ``(ea, eb)``.
    """
    ea = cfs[EA]
    eb = cfs[EB]
    _sync(ea, eb, fs, ist, gs)
    seed = _seed(key)
    n = 0
    for step in range(out_arms.shape[0]):
        arm, n = _decide(seed, n, ea, eb, fs, ist, gs, ladder, delta, leader_prob, max_tries)
        j = counts[arm] - base[arm]
        if j >= avail[arm]:
            return step, arm
        _apply_corr(arm, cache[arm, j], step, alpha, beta, counts, out_arms, out_rewards, fs,
                    ist, gs, indptr, indices, weights, cfs, cap)
    return out_arms.shape[0], -1


@numba.njit(cache=True)
def run_live(key, alpha, beta, counts, grids, have, centers, angles, radius, skey, crn, params,
             com, out_arms, out_rewards, fs, ist, gs, ladder, delta, leader_prob, max_tries,
             indptr, indices, weights, cfs, cap):
    """:func:`mabgrasp._fused.run_live` on the smoothed posterior (arguments as
    there, then as in :func:`run_cached` here)."""
    ea = cfs[EA]
    eb = cfs[EB]
    _sync(ea, eb, fs, ist, gs)
    seed = _seed(key)
    n = 0
    for step in range(out_arms.shape[0]):
        arm, n = _decide(seed, n, ea, eb, fs, ist, gs, ladder, delta, leader_prob, max_tries)
        j = counts[arm]
        if j >= have.shape[0] or not have[j]:
            return step, arm
        r = evaluate_one(grids[j], arm, j, centers, angles, radius, skey, crn, params, com)
        _apply_corr(arm, r, step, alpha, beta, counts, out_arms, out_rewards, fs, ist, gs,
                    indptr, indices, weights, cfs, cap)
    return out_arms.shape[0], -1
