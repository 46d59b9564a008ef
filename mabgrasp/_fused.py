"""Fused planning loops: Thompson decisions and their rewards in one numba loop.

The planner's Python loop costs tens of microseconds a pull, more than a
Thompson decision (a few microseconds, :mod:`mabgrasp.bandits.thompson_index`)
or one force-closure sample (about two). When the reward of the decided (arm,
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
result is the Python loop's. Their inputs are two named structures: the policy's
:class:`~mabgrasp.bandits.thompson_index.ThompsonIndex` and the sampler's
:class:`~mabgrasp.quality.reward.RewardKernel`.
"""

from __future__ import annotations

import numba
import numpy as np

from mabgrasp.bandits.thompson_index import decide, reindex, start
from mabgrasp.quality.reward import evaluate_one


@numba.njit(inline="always", cache=True)
def count_pull(arm, r, step, alpha, beta, counts, out_arms, out_rewards):
    """Count pull ``step`` (arm ``arm``, reward ``r``) in the posterior and the outputs."""
    alpha[arm] += r
    beta[arm] += 1 - r
    counts[arm] += 1
    out_arms[step] = arm
    out_rewards[step] = r


@numba.njit(cache=True)
def _apply(arm, r, step, alpha, beta, counts, out_arms, out_rewards, index):
    """Count pull ``step`` and re-index the arm."""
    count_pull(arm, r, step, alpha, beta, counts, out_arms, out_rewards)
    reindex(arm, alpha, beta, index)


@numba.njit(cache=True)
def run_cached(key, alpha, beta, counts, cache, base, avail, out_arms, out_rewards, index):
    """Decisions with rewards from ``cache``, updating the posterior after each.

    Parameters
    ----------
    key : uint64
        Stream key of this stretch's decisions.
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
    index : ThompsonIndex
        The policy's index (updated).

    Returns
    -------
    done : int
        Pulls made.
    pending : int
        The arm decided next whose reward is not cached, or -1.
    """
    seed = start(key, alpha, beta, index)
    # An int64, not the literal 0: numba would compile the whole decision chain
    # (decide, its argmax draws, beta_draw) once more for Literal[int](0) (~4 s).
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = decide(seed, n, alpha, beta, index)
        j = counts[arm] - base[arm]
        if j >= avail[arm]:
            return step, arm
        r = cache[arm, j]
        _apply(arm, r, step, alpha, beta, counts, out_arms, out_rewards, index)
    return out_arms.shape[0], -1


@numba.njit(cache=True)
def run_live(key, alpha, beta, counts, grids, have, kern, out_arms, out_rewards, index):
    """Decisions with rewards from the live sampler (common random numbers).

    Parameters
    ----------
    grids : (S, M, M) float32
        The sampler's cached SDF grids; pull index ``j`` uses ``grids[j]``.
    have : (S,) bool
        Which of them are sampled.
    kern : RewardKernel
        The sampler's kernel inputs.
    The rest as in :func:`run_cached`.

    Returns
    -------
    done, pending : int
        As in :func:`run_cached`; ``pending`` is an arm whose next shape grid is
        not sampled yet.
    """
    seed = start(key, alpha, beta, index)
    # An int64, not the literal 0: numba would compile the whole decision chain
    # (decide, its argmax draws, beta_draw) once more for Literal[int](0) (~4 s).
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = decide(seed, n, alpha, beta, index)
        j = counts[arm]
        if j >= have.shape[0] or not have[j]:
            return step, arm
        r = evaluate_one(grids[j], arm, j, kern)
        _apply(arm, r, step, alpha, beta, counts, out_arms, out_rewards, index)
    return out_arms.shape[0], -1
