"""The coordinator actor and the arm-subset actors.

:class:`Coordinator` (``num_cpus=0``) holds the authoritative global posterior.
Updates arrive as ``(key, arms, rewards)`` with a unique key per update (``(round,)``
for a batch round, ``(round, subset)`` for a split round, ``("contest",)`` for the
split scheme's final contest); a key seen before is ignored, so a retried call
can never count a sample twice, and ``sum(alpha + beta - 2)`` is exactly the
number of samples applied. After each sync it picks the global best arm (the
best posterior mean, over all arms or over the subset leaders), its credible
interval, and checks the stopping rules (budget, Eq. 5 interval width,
separation) on the global posterior. :meth:`Coordinator.progress` answers while a
plan runs.

:class:`SubsetActor` runs one policy on one disjoint subset of the arms (the
Glazebrook–Wilkinson split), sampling through its share of the worker pool. It
works in numbered rounds. Everything a round draws comes from a generator seeded
by ``(seed, subset, round)``, and the actor refuses a round unless it holds the
state that round starts from, so a restarted actor is re-sent its checkpoint
(posterior slice from the coordinator, policy state from the driver) and re-runs
the round with identical arms, pull indices and rewards.
"""

from __future__ import annotations

import copy
import hashlib
import time
from collections.abc import Hashable, Sequence

import numpy as np
import ray

from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.stopping import StoppingRule
from mabgrasp.distributed.workers import SamplePool
from mabgrasp.errors import ConfigError, MabgraspError
from mabgrasp.planner import Trace, assign_pull_indices

__all__ = ["Coordinator", "CoordinatorActor", "SubsetActor", "SubsetActorActor",
           "StaleStateError", "policy_state"]

_M32 = 0xFFFFFFFF
# Stream tags, so the coordinator, the subsets and the driver never share draws.
_TAG_COORD = 0x636F6F72
_TAG_SUBSET = 0x73756273
_TAG_LEADER = 0x6C656164
#: Policy attributes shared read-only between copies (large, never mutated),
#: and pure caches a restored policy rebuilds on demand (the Thompson ladder:
#: a function of each state alone, 1.5 MB that would otherwise ship every round).
_SHARED_ATTRS = ("table", "cache_dir", "_ladder")


class StaleStateError(MabgraspError):
    """An arm-subset actor was asked for a round its state does not start from
    (it was restarted); the driver re-sends the checkpoint and asks again."""


def _cat(parts: list, dtype) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


def policy_state(policy: Policy, *, copy_values: bool = True) -> dict:
    """A policy's mutable run state (its ``__dict__`` without shared tables).

    ``copy_values=False`` returns the live values, for a caller that
    serialises them at once (an actor method's return value).
    """
    state = {k: v for k, v in vars(policy).items() if k not in _SHARED_ATTRS}
    return copy.deepcopy(state) if copy_values else state


class Coordinator:
    """Global posterior, best arm, stopping rules, trace and progress.

    Parameters
    ----------
    n_arms : int
        ``K``.
    stopping : StoppingRule
        Checked on the global posterior after every sync (with ``check``).
    seed : int
        Seeds the tie-breaks of the best-arm choice, one stream per round.
    level : float
        Level of the reported credible interval.
    alpha0, beta0 : float
        Beta prior.
    """

    def __init__(self, n_arms: int, stopping: StoppingRule, seed: int = 0, *,
                 level: float = 0.95, alpha0: float = 1.0, beta0: float = 1.0) -> None:
        self.posterior = BetaPosterior(n_arms, alpha0, beta0)
        self.stopping = stopping
        self.seed = int(seed)
        self.level = float(level)
        self.applied: set = set()
        self.duplicates = 0
        self.pulls = 0
        self.round = -1
        self.best: int | None = None
        self.interval = (float("nan"), float("nan"))
        self.stop_reason: str | None = None
        self.stop_round: int | None = None
        self.trace = Trace()
        self.busy_s = 0.0
        self.syncs = 0
        self._t0 = time.perf_counter()

    def reset(self, n_arms: int, stopping: StoppingRule, seed: int = 0, **kwargs) -> None:
        """Start over for a new plan (a reused actor); same arguments as the constructor."""
        self.__init__(n_arms, stopping, seed, **kwargs)

    def start(self) -> None:
        """Start the plan clock (trace times are seconds since this call)."""
        self._t0 = time.perf_counter()

    def _pick_best(self, leaders, round_index: int) -> int:
        rng = np.random.default_rng([self.seed & _M32, _TAG_COORD, int(round_index) & _M32])
        mean = self.posterior.mean()
        if leaders is None:
            return int(argmax_random_tie(mean, rng)[0])
        leaders = np.asarray(leaders, dtype=np.int64)
        return int(leaders[argmax_random_tie(mean[leaders], rng)[0]])

    def sync(self, round_index: int, updates: Sequence[tuple[Hashable, np.ndarray, np.ndarray]],
             leaders: np.ndarray | None = None, check: bool = True) -> dict:
        """Apply batches (each key once), then re-pick the best arm and check stopping.

        Parameters
        ----------
        round_index : int
            The last round included.
        updates : sequence of (key, (n,) int arms, (n,) uint8 rewards)
            Arms in any integer type (they travel as uint16 when they fit).
        leaders : (m,) int64, optional
            Candidates for the best arm (subset leaders); all arms when None.
        check : bool
            Apply the stopping rules (off for the final contest).

        Returns
        -------
        dict
            ``round, pulls, best, mean, ci_low, ci_high, stop`` (the reason of the
            first rule that fired, or None) and ``applied``/``duplicates`` counts.
        """
        t0 = time.perf_counter()
        applied = 0
        for key, arms, rewards in updates:
            if key in self.applied:
                self.duplicates += 1
                continue
            arms = np.asarray(arms, dtype=np.int64)
            self.posterior.update(arms, rewards)
            self.pulls += int(arms.size)
            self.applied.add(key)
            applied += int(arms.size)
        self.round = max(self.round, int(round_index))
        best = self._pick_best(leaders, round_index)
        lo, hi = self.posterior.interval(best, self.level)
        self.best, self.interval = best, (float(lo), float(hi))
        if check and self.stop_reason is None:
            fired = self.stopping.which(self.posterior, best, self.pulls)
            if fired:
                self.stop_reason, self.stop_round = fired, int(round_index)
        tr = self.trace
        tr.pulls.append(self.pulls)
        tr.best.append(best)
        tr.mean.append(float(self.posterior.mean(best)))
        tr.ci_low.append(float(lo))
        tr.ci_high.append(float(hi))
        tr.wall_s.append(time.perf_counter() - self._t0)
        self.syncs += 1
        self.busy_s += time.perf_counter() - t0
        return {"round": self.round, "pulls": self.pulls, "best": best,
                "mean": tr.mean[-1], "ci_low": float(lo), "ci_high": float(hi),
                "stop": self.stop_reason, "applied": applied, "duplicates": self.duplicates}

    def progress(self) -> dict:
        """Pulls so far, current best arm and its interval, and the stop reason."""
        mean = float(self.posterior.mean(self.best)) if self.best is not None else float("nan")
        return {"round": self.round, "pulls": self.pulls, "best": self.best, "mean": mean,
                "ci_low": self.interval[0], "ci_high": self.interval[1],
                "stop": self.stop_reason, "syncs": self.syncs,
                "elapsed_s": time.perf_counter() - self._t0}

    def slice(self, arms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(alpha[arms], beta[arms])``: the checkpoint of one subset."""
        arms = np.asarray(arms, dtype=np.int64)
        return self.posterior.alpha[arms].copy(), self.posterior.beta[arms].copy()

    def result(self) -> dict:
        """Final state: best arm, interval, pulls, stop reason, trace and timings."""
        out = self.progress()
        best_pulls = int(round(float(self.posterior.pulls[self.best]))) \
            if self.best is not None else 0
        out.update(trace=self.trace.arrays(), busy_s=self.busy_s, duplicates=self.duplicates,
                   best_pulls=best_pulls,
                   stop_round=self.stop_round, counted=float(self.posterior.pulls.sum()),
                   updates=len(self.applied), posterior_sha256=self.posterior_digest())
        return out

    def posterior_digest(self) -> str:
        """SHA-256 of the posterior's ``alpha`` and ``beta`` arrays: two runs
        that applied the same rewards to the same arms have the same digest."""
        h = hashlib.sha256(np.ascontiguousarray(self.posterior.alpha).tobytes())
        h.update(np.ascontiguousarray(self.posterior.beta).tobytes())
        return h.hexdigest()

    def node_id(self) -> str:
        return ray.get_runtime_context().get_node_id()


#: The coordinator actor class (``num_cpus=0``).
CoordinatorActor = ray.remote(num_cpus=0)(Coordinator)


class SubsetActor:
    """Runs one policy on one subset of the arms, round by round.

    The actor is created empty and configured by :meth:`restore`, which carries
    everything a round needs, so a restarted actor (or one reused by a later
    plan) is brought up to date by the same call.
    """

    def __init__(self) -> None:
        self.config: dict | None = None
        self.version: int | None = None
        self.posterior: BetaPosterior | None = None
        self.counts: np.ndarray | None = None
        self.policy: Policy | None = None
        self.pool: SamplePool | None = None

    def restore(self, version: int, config: dict, policy: Policy,
                state: tuple[np.ndarray, np.ndarray], policy_state: dict | None) -> int:
        """Load a configuration and a checkpoint: the state after rounds ``< version``.

        Parameters
        ----------
        version : int
            The next round this state starts.
        config : dict
            ``subset_id, arms`` (global ids, ``(n_s,)``), ``seed, budget``,
            ``workers`` (the whole pool, for fail-over), ``preferred`` (this
            subset's share), ``source`` (ObjectRef) and ``source_version``,
            ``sub_batch`` (arms per decision, one pool call each), ``min_batch_s``
            (a decision is split across the share only into batches that run
            at least this long),
            ``max_in_flight_per_worker``, ``recovery_timeout_s``, ``alpha0, beta0``.
        policy : Policy
            A fresh policy; the actor works on a shallow copy.
        state : ((n_s,) alpha, (n_s,) beta)
            This subset's posterior slice (from the coordinator).
        policy_state : dict or None
            :func:`policy_state` after round ``version - 1``; None for a fresh start.
        """
        cfg = dict(config)
        if int(cfg["sub_batch"]) < 1:
            raise ConfigError(f"sub_batch must be >= 1, got {cfg['sub_batch']!r}")
        cfg["arms"] = np.asarray(cfg["arms"], dtype=np.int64)
        if self.config is None or self.pool is None or cfg["plan"] != self.config["plan"]:
            self.pool = SamplePool(cfg["workers"], cfg["source"], cfg["source_version"],
                                   preferred=cfg["preferred"],
                                   max_in_flight_per_worker=cfg["max_in_flight_per_worker"],
                                   recovery_timeout_s=cfg["recovery_timeout_s"])
        self.config = cfg
        alpha, beta = state
        self.posterior = BetaPosterior.from_arrays(alpha, beta, cfg["alpha0"], cfg["beta0"])
        # Pull indices continue where the counted samples end, so a re-run of a
        # round asks for exactly the (arm, pull) pairs of the lost attempt.
        self.counts = np.rint(self.posterior.pulls).astype(np.int64)
        # A shallow copy shares the read-only Gittins table; reset() rebuilds
        # every piece of run state.
        if self.policy is None:
            # The first draw in this process loads the numba kernels (seconds);
            # take it here, on a throw-away copy, not inside the first round.
            spare = copy.copy(policy)
            spare.reset(1, 10)
            spare.select(BetaPosterior(1), np.random.default_rng(0), 1)
        pol = copy.copy(policy)
        if hasattr(pol, "restrict"):
            # Policies with per-arm problem data (the correlated ones' grasp
            # features) keep this subset's, in local ids.
            pol.restrict(cfg["arms"])
        pol.reset(cfg["arms"].size, int(cfg["budget"]))
        if policy_state:
            vars(pol).update(copy.deepcopy(policy_state))
        self.policy = pol
        self.version = int(version)
        return self.version

    def run_round(self, round_index: int, n_pulls: int) -> dict:
        """Pull ``n_pulls`` times on this subset.

        Returns
        -------
        dict
            ``subset, round, arms`` (global, int64), ``pulls`` (pull indices),
            ``rewards`` (uint8), ``leader`` (global best-arm estimate of the
            subset), ``leader_mean``, ``policy_state`` (the checkpoint) and
            timings ``decide_s, wait_s, steps``.

        Raises
        ------
        StaleStateError
            The actor does not hold the state this round starts from.
        """
        cfg = self.config
        if cfg is None or self.version != round_index:
            raise StaleStateError(
                f"arm-subset actor holds the state before round {self.version}, "
                f"asked for round {round_index}")
        sid, seed, arms_s = int(cfg["subset_id"]), int(cfg["seed"]), cfg["arms"]
        sub_batch, min_batch_s = int(cfg["sub_batch"]), float(cfg["min_batch_s"])
        share = len(cfg["preferred"])
        rng = np.random.default_rng([seed & _M32, _TAG_SUBSET, sid, int(round_index) & _M32])
        post, policy, n_s = self.posterior, self.policy, arms_s.size
        arms_out, pulls_out, rewards_out = [], [], []
        done = steps = 0
        decide = wait = 0.0
        pc = time.perf_counter
        while done < n_pulls:
            t0 = pc()
            k = min(sub_batch, int(n_pulls) - done, n_s)
            mb = policy.max_batch(post)
            if mb > 1:
                k = min(k, mb)
            local = np.asarray(policy.select(post, rng, max(1, k)), dtype=np.int64)
            j = assign_pull_indices(self.counts, local)
            glob = arms_s[local]
            pieces = self.pool.submit_split((round_index, steps), glob, j, share, min_batch_s)
            t1 = pc()
            rewards = self.pool.gather_split(pieces)
            t2 = pc()
            post.update(local, rewards)
            policy.observe(local, rewards, post)
            arms_out.append(glob)
            pulls_out.append(j)
            rewards_out.append(rewards)
            done += int(local.size)
            steps += 1
            decide += (t1 - t0) + (pc() - t2)
            wait += t2 - t1
        lrng = np.random.default_rng([seed & _M32, _TAG_LEADER, sid, int(round_index) & _M32])
        leader = int(policy.recommend(post, lrng))
        self.version = int(round_index) + 1
        return {
            "subset": sid, "round": int(round_index),
            "arms": _cat(arms_out, np.int64), "pulls": _cat(pulls_out, np.int64),
            "rewards": _cat(rewards_out, np.uint8),
            "leader": int(arms_s[leader]), "leader_mean": float(post.mean(leader)),
            # Ray serialises the return value before the next call can touch
            # the policy, so the live state needs no copy.
            "policy_state": policy_state(policy, copy_values=False),
            "decide_s": decide, "wait_s": wait, "steps": steps,
            "resubmitted": self.pool.stats.resubmitted,
        }

    def node_id(self) -> str:
        return ray.get_runtime_context().get_node_id()

    def ping(self) -> int:
        return -1 if self.config is None else int(self.config["subset_id"])


#: The arm-subset actor class (``num_cpus=0``: it decides, the pool samples).
SubsetActorActor = ray.remote(num_cpus=0)(SubsetActor)
