"""The coordinator actor and the arm-subset actors.

:class:`Coordinator` (``num_cpus=0``) holds the authoritative global posterior.
Updates arrive as ``(key, arms, rewards)`` with a unique key per update (``(round,)``
for a batch round, ``(round, subset)`` for a split round, ``("contest", subset)`` for the
split scheme's final contest); a key seen before is ignored, so a retried call
can never count a sample twice, and ``sum(alpha + beta - 2)`` is exactly the
number of samples applied. After each sync it picks the global best arm (the
best posterior mean, over all arms or over the subset leaders), its credible
interval, and checks the stopping rules (budget, Eq. 5 interval width,
separation) on the global posterior. :meth:`Coordinator.progress` answers while a
plan runs.

:class:`SubsetActor` runs one policy on one disjoint subset of the arms (the
Glazebrook–Wilkinson split) and samples its own pulls on its own CPU. It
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
from dataclasses import dataclass

import numpy as np
import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.step import apply, assign_pull_indices, batch_size, step
from mabgrasp.bandits.stopping import StoppingRule
from mabgrasp.errors import ConfigError, MabgraspError, check_int
from mabgrasp.result import Trace
from mabgrasp.rng import TAG_COORD, TAG_LEADER, TAG_SUBSET, generator

__all__ = ["Coordinator", "CoordinatorActor", "SubsetActor", "SubsetActorActor",
           "SubsetConfig", "SubsetRound", "StaleStateError", "Verdict"]

class StaleStateError(MabgraspError):
    """An arm-subset actor was asked for a round its state does not start from
    (it was restarted); the driver re-sends the checkpoint and asks again."""


def _cat(parts: list, dtype) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


@dataclass(frozen=True)
class Verdict:
    """The coordinator's answer to a sync.

    Attributes
    ----------
    round : int
        The last round included.
    pulls : int
        Samples applied so far.
    best : int
        The global best-arm estimate.
    mean, ci_low, ci_high : float
        Its posterior mean and credible interval.
    stop : str or None
        The first stopping rule that fired, or None.
    applied, duplicates : int
        Samples applied by this sync, and updates ignored so far as repeats.
    """

    round: int
    pulls: int
    best: int
    mean: float
    ci_low: float
    ci_high: float
    stop: str | None
    applied: int
    duplicates: int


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
        rng = generator(self.seed, TAG_COORD, int(round_index))
        mean = self.posterior.mean()
        if leaders is None:
            return int(argmax_random_tie(mean, rng)[0])
        leaders = np.asarray(leaders, dtype=np.int64)
        return int(leaders[argmax_random_tie(mean[leaders], rng)[0]])

    def sync(self, round_index: int, updates: Sequence[tuple[Hashable, np.ndarray, np.ndarray]],
             leaders: np.ndarray | None = None, check: bool = True) -> Verdict:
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
        Verdict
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
        tr.append(self.pulls, best, self.posterior.mean(best), lo, hi,
                  time.perf_counter() - self._t0)
        self.syncs += 1
        self.busy_s += time.perf_counter() - t0
        return Verdict(round=self.round, pulls=self.pulls, best=best, mean=tr.mean[-1],
                       ci_low=float(lo), ci_high=float(hi), stop=self.stop_reason,
                       applied=applied, duplicates=self.duplicates)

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
    """Runs one policy on one subset of the arms, round by round, and samples
    that subset's pulls itself (Glazebrook and Wilkinson's independent
    sub-problems): no sample pool between a subset's decision and its rewards.

    Samples are pure functions of (seed, arm, pull), so where a pull is
    evaluated changes no answer. The actor syncs with the coordinator once a
    round, through the driver. It is created empty and configured by
    :meth:`restore`, which carries everything a round needs, so a restarted
    actor (or one reused by a later plan) is brought up to date by the same call.
    """

    def __init__(self) -> None:
        self.config: SubsetConfig | None = None
        self.version: int | None = None
        self.posterior: BetaPosterior | None = None
        self.counts: np.ndarray | None = None
        self.policy: Policy | None = None
        self.source = None
        self._source_version: int | None = None
        self.samples = 0

    def restore(self, version: int, config: SubsetConfig, policy: Policy,
                state: tuple[np.ndarray, np.ndarray], policy_state: dict | None) -> int:
        """Load a configuration and a checkpoint: the state after rounds ``< version``.

        Parameters
        ----------
        version : int
            The next round this state starts.
        config : SubsetConfig
        policy : Policy
            A prepared policy; the actor works on a shallow copy.
        state : ((n_s,) alpha, (n_s,) beta)
            This subset's posterior slice (from the coordinator).
        policy_state : dict or None
            ``policy.state_dict()`` after round ``version - 1``; None for a fresh start.
        """
        cfg = config
        if self.source is None or self._source_version != cfg.source_version:
            # A private copy: object-store arrays are read-only, and numba
            # compiles separate specialisations for read-only arrays.
            self.source = copy.deepcopy(ray.get(cfg.source[0]))
            self._source_version = cfg.source_version
            self.samples = 0
        self.config = cfg
        alpha, beta = state
        self.posterior = BetaPosterior.from_arrays(alpha, beta, cfg.alpha0, cfg.beta0)
        # Pull indices continue where the counted samples end, so a re-run of a
        # round asks for exactly the (arm, pull) pairs of the lost attempt.
        self.counts = np.rint(self.posterior.pulls).astype(np.int64)
        if self.policy is None:
            # The first draw in this process loads the numba kernels (seconds);
            # take it here, on a throw-away copy, not inside the first round.
            spare = copy.copy(policy)
            spare.reset(1, 10)
            spare.select(BetaPosterior(1), np.random.default_rng(0), 1)
        pol = copy.copy(policy)
        pol.prepare(cfg.context)
        if policy_state:
            pol.load_state_dict(policy_state)
        self.policy = pol
        self.version = int(version)
        return self.version

    def run_round(self, round_index: int, n_pulls: int, arm: int | None = None) -> SubsetRound:
        """Pull ``n_pulls`` times on this subset.

        Parameters
        ----------
        round_index : int
        n_pulls : int
        arm : int, optional
            A global arm of this subset to pull ``n_pulls`` times instead of
            asking the policy (the split scheme's final contest of the leaders).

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
        sid, seed, arms_s = cfg.subset_id, cfg.seed, cfg.arms
        sub_batch = cfg.sub_batch
        rng = generator(seed, TAG_SUBSET, sid, int(round_index))
        post, policy, n_s = self.posterior, self.policy, arms_s.size
        arms_out, rewards_out = [], []
        done = steps = 0
        decide = sample = 0.0
        pc = time.perf_counter
        fixed = None if arm is None else int(np.searchsorted(arms_s, int(arm)))
        if fixed is not None and (fixed >= n_s or arms_s[fixed] != arm):
            raise ConfigError(f"arm {arm} is not in subset {sid}")
        while done < n_pulls:
            t0 = pc()
            k = batch_size(policy, post, int(n_pulls) - done, min(sub_batch, n_s))
            if fixed is None:
                local, j = step(policy, post, self.counts, rng, k)
            else:
                local = np.full(int(n_pulls) - done, fixed, dtype=np.int64)
                j = assign_pull_indices(self.counts, local)
            glob = arms_s[local]
            t1 = pc()
            rewards = self.source.pull(glob, j)
            t2 = pc()
            apply(policy, post, local, rewards)
            arms_out.append(glob)
            rewards_out.append(rewards)
            done += int(local.size)
            steps += 1
            decide += (t1 - t0) + (pc() - t2)
            sample += t2 - t1
        self.samples += done
        lrng = generator(seed, TAG_LEADER, sid, int(round_index))
        leader = int(policy.recommend(post, lrng))
        self.version = int(round_index) + 1
        return SubsetRound(
            subset=sid, round=int(round_index), arms=_cat(arms_out, np.int64),
            rewards=_cat(rewards_out, np.uint8), leader=int(arms_s[leader]),
            policy_state=policy.state_dict(), decide_s=decide, sample_s=sample, steps=steps)

    def stats(self) -> dict:
        """Samples evaluated since the source was loaded."""
        return {"samples": self.samples}

    def node_id(self) -> str:
        return ray.get_runtime_context().get_node_id()

    def ping(self) -> int:
        return -1 if self.config is None else self.config.subset_id


@dataclass(frozen=True)
class SubsetConfig:
    """What an arm-subset actor is told about its plan (sent with each restore).

    Attributes
    ----------
    subset_id : int
    arms : (n_s,) int64
        The subset's global arm ids, sorted.
    seed : int
    context : PolicyContext
        The subset's problem as its policy sees it (its arms' grasp features).
    source : list of one ObjectRef
        The reward source in the object store (in a list, so Ray passes the
        reference and the actor fetches it only when ``source_version`` is new).
    source_version : int
        Which plan's source that is.
    sub_batch : int
        Arms per decision.
    alpha0, beta0 : float
        Beta prior.
    """

    subset_id: int
    arms: np.ndarray
    seed: int
    context: PolicyContext
    source: list
    source_version: int
    sub_batch: int
    alpha0: float = 1.0
    beta0: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sub_batch", check_int("sub_batch", self.sub_batch, 1))
        object.__setattr__(self, "arms", np.asarray(self.arms, dtype=np.int64))


@dataclass(frozen=True)
class SubsetRound:
    """What an arm-subset actor sends back after a round.

    Attributes
    ----------
    subset, round : int
    arms : (n,) int64
        Global arm ids pulled, in order.
    rewards : (n,) uint8
    leader : int
        The subset's best-arm estimate (global id).
    policy_state : dict
        ``policy.state_dict()`` after the round: the checkpoint the driver keeps.
    decide_s, sample_s : float
        Seconds deciding and sampling.
    steps : int
        Decisions made.
    """

    subset: int
    round: int
    arms: np.ndarray
    rewards: np.ndarray
    leader: int
    policy_state: dict
    decide_s: float
    sample_s: float
    steps: int


#: The arm-subset actor class. It computes, but asks Ray for no CPU so that warm
#: sample workers of earlier batch plans do not starve it; the split scheme
#: spreads the subsets over the nodes (``SPREAD``) and starts no sample workers.
SubsetActorActor = ray.remote(num_cpus=0)(SubsetActor)
