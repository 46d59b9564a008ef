"""Fused planning loops: Thompson decisions and their rewards in one numba loop.

The planner's Python loop costs tens of microseconds a pull, more than a
Thompson decision (a few microseconds, :mod:`mabgrasp.bandits._thompson`) or
one force-closure sample (about two). When the reward of the decided (arm,
pull) can be had inside numba, these loops run whole stretches of decisions
between the planner's check points and return to Python only when it cannot:

* :func:`run_cached` looks rewards up in a per-arm cache filled ahead of time
  from a source whose rewards are cheap lookups (outcome tables, synthetic arms);
* :func:`run_live` evaluates the live grasp sampler's reward of exactly the
  decided (arm, pull), on a shape grid already in the sampler's cache, so no
  sample is ever evaluated that the plan does not use.

Both stop with ``pending`` = the decided arm when they cannot produce its reward
(not cached, or its shape grid not sampled yet); the planner then pulls it in
Python and resumes. Rewards are pure functions of (arm, pull index), so the
result is the Python loop's.
"""

from __future__ import annotations

import numba
import numpy as np

from mabgrasp.bandits._draws import _seed
from mabgrasp.bandits._thompson import _decide, _index_arm, _sync
from mabgrasp.quality.contacts import evaluate_one


@numba.njit(cache=True)
def _apply(arm, r, step, alpha, beta, counts, out_arms, out_rewards, fs, ist, gs):
    """Count pull ``step`` (arm ``arm``, reward ``r``) and re-index the arm."""
    alpha[arm] += r
    beta[arm] += 1 - r
    counts[arm] += 1
    out_arms[step] = arm
    out_rewards[step] = r
    _index_arm(arm, alpha[arm], beta[arm], fs, ist, gs)


@numba.njit(cache=True)
def run_cached(key, alpha, beta, counts, cache, base, avail, out_arms, out_rewards, fs, ist, gs,
               ladder, delta, leader_prob, max_tries):
    """Decisions with rewards from ``cache``, updating the posterior after each.

    Parameters
    ----------
    key : uint64
    alpha, beta : (K,) float64
        Posterior (updated).
    counts : (K,) int64
        Pulls so far per arm (updated).
    cache : (K, W) uint8
        ``cache[k, j]`` is arm ``k``'s reward at pull index ``base[k] + j``.
    base, avail : (K,) int64
        Where each row starts, and how many entries are valid.
    out_arms, out_rewards : (n,) int64, (n,) uint8
        Filled with the pulls made (at most ``n``).
    fs, ist, gs, ladder, delta, leader_prob, max_tries
        The Thompson index and parameters (see :func:`~mabgrasp.bandits._thompson.ts_choose`).

    Returns
    -------
    done : int
        Pulls made.
    pending : int
        The arm decided next whose reward is not cached, or -1.
    """
    _sync(alpha, beta, fs, ist, gs)
    seed = _seed(key)
    # An int64, not the literal 0: numba would compile the whole decision chain
    # (_decide, _one_argmax, beta_draw) once more for Literal[int](0) (~4 s).
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = _decide(seed, n, alpha, beta, fs, ist, gs, ladder, delta, leader_prob,
                         max_tries)
        j = counts[arm] - base[arm]
        if j >= avail[arm]:
            return step, arm
        r = cache[arm, j]
        _apply(arm, r, step, alpha, beta, counts, out_arms, out_rewards, fs, ist, gs)
    return out_arms.shape[0], -1


@numba.njit(cache=True)
def run_live(key, alpha, beta, counts, grids, have, centers, angles, radius, skey, crn, params,
             com, out_arms, out_rewards, fs, ist, gs, ladder, delta, leader_prob, max_tries):
    """Decisions with rewards from the live sampler (common random numbers).

    Parameters
    ----------
    grids : (S, M, M) float32
        The sampler's cached SDF grids; pull index ``j`` uses ``grids[j]``.
    have : (S,) bool
        Which of them are sampled.
    centers, angles, radius, skey, crn, params, com
        The sampler's candidates and parameters (see
        :func:`~mabgrasp.quality.contacts.evaluate_batch`).
    The rest as in :func:`run_cached`.

    Returns
    -------
    done, pending : int
        As in :func:`run_cached`; ``pending`` is an arm whose next shape grid is
        not sampled yet.
    """
    _sync(alpha, beta, fs, ist, gs)
    seed = _seed(key)
    # An int64, not the literal 0: numba would compile the whole decision chain
    # (_decide, _one_argmax, beta_draw) once more for Literal[int](0) (~4 s).
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = _decide(seed, n, alpha, beta, fs, ist, gs, ladder, delta, leader_prob,
                         max_tries)
        j = counts[arm]
        if j >= have.shape[0] or not have[j]:
            return step, arm
        r = evaluate_one(grids[j], arm, j, centers, angles, radius, skey, crn, params, com)
        _apply(arm, r, step, alpha, beta, counts, out_arms, out_rewards, fs, ist, gs)
    return out_arms.shape[0], -1
