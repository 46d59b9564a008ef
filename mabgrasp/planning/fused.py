"""Fused planning loops: a policy's decisions and their rewards in one numba loop.

The planner's Python loop costs tens of microseconds a pull, more than a
Thompson decision (a few microseconds, :mod:`mabgrasp.bandits.thompson_index`)
or one force-closure sample (about two). When the policy is a
:class:`~mabgrasp.bandits.fused_form.FusedPolicy` and the reward of the decided
(arm, pull) can be had inside numba, these loops run whole stretches of
decisions between the planner's check points and return to Python only when it
cannot:

* :func:`run_cached` looks rewards up in a per-arm cache filled ahead of time
  from a source whose rewards are cheap lookups
  (:class:`~mabgrasp.models.contract.CachedRewards`: outcome tables, synthetic arms);
* :func:`run_live` evaluates the source's reward of exactly the decided (arm,
  pull) with the model's own numba evaluator
  (:class:`~mabgrasp.models.contract.LiveRewards`, :mod:`mabgrasp.models.live`;
  the planar sampler's on its cached shape grids), so no sample is ever
  evaluated that the plan does not use.

The two loops serve every fused policy: the policy's state is one
``NamedTuple`` and the loops call its declared numba functions
(:mod:`mabgrasp.bandits.fused_form`), chosen by that ``NamedTuple``'s class when
numba compiles the loop (:mod:`mabgrasp.typed_dispatch`). After each reward
they make the one posterior update (:func:`~mabgrasp.bandits.posterior.add_reward`)
and the policy's update, the same functions the Python path calls.

Both stop with ``pending`` = the decided arm when they cannot produce its reward
(not cached, or not available in numba yet); the planner then pulls it in
Python and resumes. Rewards are pure functions of (arm, pull index), so the
result is the Python loop's.
"""

#: numba cache salt: 47c71499b6cefbda (tools/numba_salt.py)
from __future__ import annotations

import time

import numba
import numpy as np

from mabgrasp.bandits.fused_form import FusedPolicy, fused_decide, fused_start, fused_update
from mabgrasp.bandits.posterior import add_reward
from mabgrasp.bandits.step import apply, assign_pull_indices
from mabgrasp.models.contract import CachedRewards, LiveRewards
from mabgrasp.models.live import live_reward

_start = fused_start.fn
_decide = fused_decide.fn
_update = fused_update.fn
_live_reward = live_reward.fn


@numba.njit(inline="always", cache=True)
def _learn(arm, r, step, alpha, beta, counts, out_arms, out_rewards, state):
    """Count pull ``step`` (arm ``arm``, reward ``r``): the posterior, the
    counts and outputs, then the policy's update."""
    add_reward(alpha, beta, arm, r)
    counts[arm] += 1
    out_arms[step] = arm
    out_rewards[step] = r
    _update(state, arm, r, alpha, beta)


@numba.njit(cache=True)
def run_cached(key, alpha, beta, counts, cache, base, avail, out_arms, out_rewards, state):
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
    state : NamedTuple
        The policy's ``fused_state`` (updated), its class registered by a
        :class:`~mabgrasp.bandits.fused_form.FusedForm`.

    Returns
    -------
    done : int
        Pulls made.
    pending : int
        The arm decided next whose reward is not cached, or -1.
    """
    seed = _start(state, key, alpha, beta)
    # An int64, not the literal 0: numba would compile the whole decision chain
    # (decide, its argmax draws, beta_draw) once more for Literal[int](0) (~4 s).
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = _decide(state, seed, n, alpha, beta)
        j = counts[arm] - base[arm]
        if j >= avail[arm]:
            return step, arm
        _learn(arm, cache[arm, j], step, alpha, beta, counts, out_arms, out_rewards, state)
    return out_arms.shape[0], -1


@numba.njit(cache=True)
def run_live(key, alpha, beta, counts, inputs, ids, out_arms, out_rewards, state):
    """Decisions with rewards from the model's numba evaluator.

    Parameters
    ----------
    inputs : NamedTuple
        The source's ``live_rewards()``, its class registered with
        :data:`mabgrasp.models.live.live_reward`.
    ids : (K,) int64
        The source's arm id of each decided arm (``arange(K)`` for a whole
        problem; a subset's global ids in the split scheme), so a reward is
        that of (global arm, pull) wherever it is decided.
    The rest as in :func:`run_cached`.

    Returns
    -------
    done, pending : int
        As in :func:`run_cached`; ``pending`` is an arm whose next reward the
        evaluator cannot give yet (under the planar model: its shape grid is
        not sampled).
    """
    seed = _start(state, key, alpha, beta)
    # An int64, not the literal 0 (see run_cached).
    n = np.int64(0)
    for step in range(out_arms.shape[0]):
        arm, n = _decide(state, seed, n, alpha, beta)
        r = _live_reward(inputs, ids[arm], counts[arm])
        if r < 0:
            return step, arm
        _learn(arm, r, step, alpha, beta, counts, out_arms, out_rewards, state)
    return out_arms.shape[0], -1


def fused_mode(source: object, policy: object) -> str | None:
    """Which fused loop can serve ``policy`` on ``source``: ``"cached"`` (the
    source looks rewards up ahead), ``"live"`` (it evaluates them in numba now),
    or None (the policy decides in Python, or the source can do neither)."""
    if not isinstance(policy, FusedPolicy):
        return None
    if isinstance(source, CachedRewards):
        return "cached"
    if isinstance(source, LiveRewards) and source.live_rewards() is not None:
        return "live"
    return None


class FusedLoop:
    """Stretches of fused decisions of one policy on one reward source.

    The one driver of :func:`run_cached` / :func:`run_live`: the serial
    planner and the split scheme's arm subsets both pull through it
    (:class:`~mabgrasp.planning.stepper.Stepper`). It keeps the per-arm reward
    cache of the cached path and the output buffers, and pulls in Python the
    one arm a loop stops at.

    Parameters
    ----------
    source : reward source
        ``n_arms``, ``pull(arms, j)`` and ``rewards_ahead`` (cached) or
        ``live_rewards()`` (live); an optional ``arm_ids`` ((K,) int64) maps
        its arms to the sampler's (an arm subset's view).
    policy : FusedPolicy
        Prepared.
    mode : {"cached", "live"}
        From :func:`fused_mode`.
    cache_width : int
        Rewards cached ahead per arm on the cached path.
    """

    def __init__(self, source, policy: FusedPolicy, mode: str, cache_width: int = 64) -> None:
        self.source = source
        self.policy = policy
        self.mode = mode
        self.cache_width = int(cache_width)
        ids = getattr(source, "arm_ids", None)
        n = int(source.n_arms)
        self._ids = (
            np.arange(n, dtype=np.int64)
            if ids is None
            else np.ascontiguousarray(ids, dtype=np.int64)
        )
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._buf = (np.empty(0, np.int64), np.empty(0, np.uint8))

    def _cached_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cached path's reward rows, their bases and valid lengths."""
        if self._cache is None:
            raise RuntimeError("the cached rows are made on the first cached run")
        return self._cache

    def run(self, key, posterior, counts: np.ndarray, room: int):
        """Up to ``room`` pulls (at least one), updating ``posterior``, ``counts``
        and the policy.

        Parameters
        ----------
        key : uint64
            Stream key of this stretch's decisions.
        posterior : BetaPosterior
        counts : (K,) int64
            Pulls so far per arm (updated); arm ``k``'s next pull index.
        room : int
            Most pulls to make.

        Returns
        -------
        arms : (n,) int64
            The arms pulled, in order (a view of a buffer reused by the next call).
        rewards : (n,) uint8
        decide_s, sample_s : float
            Seconds in the loop, and preparing or pulling in Python.
        """
        pc = time.perf_counter
        t_a = pc()
        if self._buf[0].shape[0] < room:
            self._buf = (np.empty(room, np.int64), np.empty(room, np.uint8))
        if self.mode == "cached" and self._cache is None:
            # Rows start at pull 0 whatever the counts: an arm already past its
            # row is refilled when it is decided. Where the rows end decides
            # where a stretch stops (and the next draws a new stream key), so
            # this geometry is part of what a seed produces: keep it.
            n = posterior.n_arms
            rewards, lengths = self.source.rewards_ahead(
                np.arange(n), np.zeros(n, np.int64), self.cache_width
            )
            self._cache = (
                np.ascontiguousarray(rewards, dtype=np.uint8),
                np.zeros(n, np.int64),
                np.asarray(lengths, dtype=np.int64).copy(),
            )
        out_arms, out_rewards = self._buf[0][:room], self._buf[1][:room]
        state = self.policy.fused_state(posterior)
        t_b = pc()
        if self.mode == "cached":
            cache, base, avail = self._cached_rows()
            done, pending = run_cached(
                key,
                posterior.alpha,
                posterior.beta,
                counts,
                cache,
                base,
                avail,
                out_arms,
                out_rewards,
                state,
            )
        else:
            done, pending = run_live(
                key,
                posterior.alpha,
                posterior.beta,
                counts,
                self.source.live_rewards(),
                self._ids,
                out_arms,
                out_rewards,
                state,
            )
        t_c = pc()
        sample = t_b - t_a
        if pending >= 0:
            out_arms[done] = pending
            out_rewards[done] = self._pull_pending(int(pending), posterior, counts)
            done += 1
            sample += pc() - t_c
        return out_arms[:done], out_rewards[:done], t_c - t_b, sample

    def _pull_pending(self, arm: int, posterior, counts: np.ndarray) -> int:
        """Pull ``arm`` in Python (refilling its cache row where there is one)."""
        arms = np.array([arm], dtype=np.int64)
        j = assign_pull_indices(counts, arms)
        r = None
        if self.mode == "cached":
            rewards, lengths = self.source.rewards_ahead(arms, j, self.cache_width)
            if lengths[0] > 0:
                cache, base, avail = self._cached_rows()
                cache[arm, : lengths[0]] = rewards[0, : lengths[0]]
                base[arm] = j[0]
                avail[arm] = lengths[0]
                r = np.ascontiguousarray(rewards[0, :1], dtype=np.uint8)
        if r is None:
            r = np.asarray(self.source.pull(arms, j), dtype=np.uint8)
        apply(self.policy, posterior, arms, r)
        return int(r[0])
