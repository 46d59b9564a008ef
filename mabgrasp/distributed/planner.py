"""The distributed planner (driver side): :func:`plan_distributed` and
:func:`brute_force_distributed`.

Two schemes share one worker pool and one coordinator:

``batch``
    One policy, in this process, draws ``M = arms_per_round`` arms per round
    (``select(posterior, rng, k=M)``: batch Thompson, top-two Thompson, Gittins
    top-M, uniform). The pool evaluates the round; the posterior is updated with
    all ``M`` rewards. To hide the round trip, ``rounds_in_flight`` rounds are
    pipelined: round ``r`` is drawn from the posterior after rounds ``< r -
    rounds_in_flight + 1`` (1 gives the plain batch law). Every ``sync_every``
    rounds the updates go to the coordinator, which checks the stopping rules.
``split``
    The arms are divided into ``M`` disjoint random subsets (Glazebrook &
    Wilkinson's split for parallel Gittins). Each :class:`SubsetActor` runs its
    own policy on its subset with its share of the workers; after every round
    the coordinator merges the subsets' samples, keeps the global best (the best
    posterior mean among the subset leaders) and checks the stopping rules
    globally. A final contest then gives each of the ``M`` leaders the same
    number of extra pulls (``contest_fraction`` of the budget, reserved from
    it) and picks the best posterior mean, so the answer is the global best
    and not one subset's.

Reproducibility: every decision is drawn from a generator seeded by ``seed``
(and the round and subset), results are applied in round order, and the
stopping verdict of a sync is acted on one sync later (so how many rounds are
in flight when a rule fires never depends on timing). The answer for a seed
therefore does not depend on completion order, on the number of workers, or on
worker or subset-actor failures.

Fault tolerance: the coordinator holds the authoritative posterior and applies
each batch once by its key. Workers and subset actors restart
(``max_restarts``); lost batches are re-sent with the same ``(arm, pull)``
indices; a restarted subset actor is re-sent its checkpoint and re-runs the
round.
"""

from __future__ import annotations

import copy
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.bandits.registry import make_policy_with
from mabgrasp.distributed.coordinator import (
    CoordinatorActor,
    StaleStateError,
    SubsetActorActor,
)
from mabgrasp.distributed.session import connect
from mabgrasp.distributed.workers import (
    SYSTEM_FAILURES,
    SamplePool,
    compact_indices,
    start_workers,
)
from mabgrasp.errors import ClusterError, ConfigError, check_int
from mabgrasp.planner import PlanResult, assign_pull_indices, build_stopping, grasp_geometry
from mabgrasp.sampler import BruteForce

__all__ = ["DistributedConfig", "DistributedPlan", "DistributedBruteForce", "WarmActors",
           "plan_distributed", "brute_force_distributed", "resolve_source"]

_M32 = 0xFFFFFFFF
_TAG_POLICY = 0x706C616E  # the serial Planner's policy stream
_TAG_SPLIT = 0x73706C74
_TAG_RECOMMEND = 0x72656331
SCHEMES = ("batch", "split")
#: Default pulls between coordinator syncs in the batch scheme: a sync costs
#: about a millisecond of Ray round trip, a round of 8 pulls tens of microseconds.
_SYNC_PULLS = 64


@dataclass(frozen=True)
class DistributedConfig:
    """Settings of a distributed plan (validated on construction).

    Attributes
    ----------
    scheme : {"batch", "split"}
    workers : int
        Sample-worker actors (``num_cpus=1`` each), ``>= 1``.
    arms_per_round : int
        ``M``: arms drawn per round (batch) or number of subsets (split);
        ``1 <= M <= K`` (checked against ``K`` by :func:`plan_distributed`).
    max_pulls : int
        Total pull budget, contest included.
    epsilon : float, optional
        Also stop by Eq. 5 (or separation) at this width.
    rule : {"interval", "separation"}
    seed : int
    rounds_in_flight : int
        Batch scheme: rounds pipelined (1 = plain batch law). With more, the
        schedule-based policies (pruning, halving) also see rewards one round
        late.
    sync_every : int, optional
        Batch scheme: rounds per coordinator sync (stopping check and trace
        row); default ``ceil(64 / M)``.
    round_pulls : int, optional
        Split scheme: pulls per round over all subsets (a sync, a stopping
        check and a trace row each); default ``max(2 M sub_batch, budget / 100)``.
    sub_batch : int, optional
        Split scheme: arms a subset draws per decision (one pool call each);
        default ``max(32, n_s // 32)`` for subsets of ``n_s`` arms (see
        :meth:`sub_batch_for`).
    contest_fraction : float
        Split scheme: share of ``max_pulls`` reserved for the final contest of
        the ``M`` leaders, in [0, 0.5].
    min_batch_s : float
        A round is split across workers only into batches that run at least
        this long (at the per-sample cost the pool has measured).
    target_batch_samples : int
        Brute force: samples per batch (about 30 ms of work at 2 us a sample).
    max_in_flight_per_worker : int
    recovery_timeout_s : float
        How long to wait for a dead worker or subset actor to come back.
    setup_timeout_s : float
        How long actor creation and warm-up may take.
    """

    scheme: str = "batch"
    workers: int = 2
    arms_per_round: int = 8
    max_pulls: int = 10_000
    epsilon: float | None = None
    rule: str = "interval"
    seed: int = 0
    rounds_in_flight: int = 2
    sync_every: int | None = None
    round_pulls: int | None = None
    sub_batch: int | None = None
    contest_fraction: float = 0.05
    min_batch_s: float = 0.005
    target_batch_samples: int = 16384
    max_in_flight_per_worker: int = 2
    recovery_timeout_s: float = 120.0
    setup_timeout_s: float = 120.0

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"scheme must be 'batch' or 'split', got {self.scheme!r}")
        for name, low, optional in (
                ("workers", 1, False), ("arms_per_round", 1, False), ("max_pulls", 1, False),
                ("seed", -(2**63), False), ("rounds_in_flight", 1, False),
                ("sync_every", 1, True), ("round_pulls", 1, True), ("sub_batch", 1, True),
                ("target_batch_samples", 1, False), ("max_in_flight_per_worker", 1, False)):
            v = getattr(self, name)
            if not (optional and v is None):
                object.__setattr__(self, name, check_int(name, v, low))
        if not (isinstance(self.contest_fraction, int | float)
                and 0.0 <= self.contest_fraction <= 0.5):
            raise ConfigError(
                f"contest_fraction must be in [0, 0.5], got {self.contest_fraction!r}")
        for name in ("recovery_timeout_s", "setup_timeout_s", "min_batch_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a number > 0, got {v!r}")
        # build_stopping validates epsilon and rule.
        build_stopping(self.max_pulls, self.epsilon, self.rule)

    def sub_batch_for(self, n_s: int) -> int:
        """Arms per decision in a subset of ``n_s`` arms.

        A pool call costs about a millisecond of Ray round trip beside 2 us a
        sample, so a decision of 32 arms is call-bound. Larger subsets take
        larger decisions, 1/32 of the subset: batch draws of a Thompson policy
        lose little to the delayed feedback (Kandasamy et al., "Parallelised
        Bayesian optimisation via Thompson sampling", AISTATS 2018, bound the
        regret of batch Thompson sampling within a constant factor of the
        sequential one), and a decision over 1/32 of the arms still leaves
        most of them undrawn. Subsets up to 1,055 arms keep 32; the default
        is a function of the subset size only, so runs stay reproducible.
        """
        if self.sub_batch is not None:
            return self.sub_batch
        return max(32, int(n_s) // 32)

    def check_arms(self, n_arms: int) -> None:
        """Raise ConfigError unless ``arms_per_round <= K``."""
        if self.arms_per_round > n_arms:
            what = "subsets" if self.scheme == "split" else "arms per round"
            raise ConfigError(f"arms_per_round ({what}) must be in [1, {n_arms}] "
                              f"for {n_arms} arms, got {self.arms_per_round}")


def resolve_source(problem, *, seed: int = 0, crn: bool = True, source=None):
    """The reward source of ``problem``.

    Parameters
    ----------
    problem : GraspProblem or reward source
        A grasp problem gives ``problem.sampler(seed, crn=crn)``; anything else
        with ``n_arms`` and ``pull(arms, pulls)`` (e.g. BernoulliArms or an
        OutcomeTable) is used as it is.
    source : reward source, optional
        Overrides ``problem``.
    """
    src = source if source is not None else problem
    if source is None and callable(getattr(problem, "sampler", None)) \
            and hasattr(problem, "candidates"):
        src = problem.sampler(seed, crn=crn)
    if not (hasattr(src, "n_arms") and callable(getattr(src, "pull", None))):
        raise ConfigError(f"expected a GraspProblem or a reward source with n_arms and pull(), "
                          f"got {type(src).__name__}")
    n = int(src.n_arms)
    if n < 1:
        raise ConfigError("the reward source has no arms")
    return src


def _make_policy(policy: str | Policy, gamma: float) -> Policy:
    if isinstance(policy, Policy):
        return policy
    if not isinstance(policy, str):
        raise ConfigError(f"policy must be a name or a Policy, got {type(policy).__name__}")
    return make_policy_with(policy, {"gamma": gamma})


def _plain_recommend(policy: Policy) -> bool:
    return type(policy).recommend is Policy.recommend


def _kill(actors) -> None:
    for actor in actors:
        if actor is None:
            continue
        try:
            ray.kill(actor, no_restart=True)
        except Exception:  # already gone, or Ray is shutting down
            pass


def _acquire_workers(warm: WarmActors | None, n: int, options: dict | None) -> tuple[list, int]:
    """``n`` sample workers (warm ones, else new) and the source version to load."""
    if warm is not None:
        return warm.workers_for(n, options), warm.next_version()
    return start_workers(n, options=options), 0


def _new_coordinator(options: dict | None, *args):
    here = ray.get_runtime_context().get_node_id()
    # On the driver's node (hard: a soft preference was seen landing elsewhere):
    # it holds the authoritative posterior, which should not depend on any
    # other node staying up.
    pin = NodeAffinitySchedulingStrategy(here, soft=False)
    opts = {"scheduling_strategy": pin, "max_restarts": 0}
    opts.update(options or {})
    return CoordinatorActor.options(**opts).remote(*args)


def _new_subsets(m: int, options: dict | None) -> list:
    opts = {"max_restarts": -1, "max_task_retries": 0, "scheduling_strategy": "SPREAD"}
    opts.update(options or {})
    return [SubsetActorActor.options(**opts).remote() for _ in range(m)]


class WarmActors:
    """Actors kept alive between plans, so consecutive plans skip their start-up.

    Creating an actor costs seconds here (a new process importing mabgrasp and
    numba). Pass one ``WarmActors`` to several :func:`plan_distributed` calls
    inside one Ray session; each plan re-sends its source and configuration
    (tagged with a new version), exactly as after a restart. ``actor_options``
    apply when an actor is first created.

    Example::

        with ray_session(), WarmActors() as warm:
            for shape in shapes:
                plan_distributed(shape, scheme="split", actors=warm)
    """

    def __init__(self) -> None:
        self.workers: list = []
        self.subsets: list = []
        self.coordinator = None
        self._version = 0

    def next_version(self) -> int:
        self._version += 1
        return self._version

    def workers_for(self, n: int, options: dict | None = None) -> list:
        if len(self.workers) < n:
            self.workers += start_workers(n - len(self.workers), first_id=len(self.workers),
                                          options=options)
        return self.workers[:n]

    def subsets_for(self, m: int, options: dict | None = None) -> list:
        if len(self.subsets) < m:
            self.subsets += _new_subsets(m - len(self.subsets), options)
        return self.subsets[:m]

    def coordinator_for(self, options: dict | None = None):
        if self.coordinator is None:
            self.coordinator = _new_coordinator(options, 1, build_stopping(1), 0)
        return self.coordinator

    def close(self) -> None:
        """Kill all the actors."""
        _kill([*self.subsets, *self.workers, self.coordinator])
        self.workers, self.subsets, self.coordinator = [], [], None

    def __enter__(self) -> WarmActors:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class _Timing:
    decide_s: float = 0.0
    coord_wait_s: float = 0.0
    coord_submit_s: float = 0.0
    syncs: int = 0
    rounds: int = 0
    restores: int = 0
    subset_decide_s: float = 0.0
    subset_steps: int = 0
    failures: list = field(default_factory=list)


class DistributedPlan:
    """One distributed plan: its actors, its loop and its result.

    Created and run by :func:`plan_distributed`; the ``on_round`` hook receives
    it, so callers can watch a running plan (``coordinator.progress``) or, in
    tests, kill the node of an actor (:meth:`actor_nodes`).

    Attributes
    ----------
    workers : list of ActorHandle
    subsets : list of ActorHandle
        Arm-subset actors (split scheme).
    subset_arms : list of (n_s,) int64
    coordinator : ActorHandle
    pool : SamplePool
        The driver's pool (batch rounds, contest).
    """

    def __init__(self, source, policy: Policy, cfg: DistributedConfig, *,
                 on_round: Callable[[DistributedPlan, int], None] | None = None,
                 progress: bool = False, actor_options: dict | None = None,
                 warm: WarmActors | None = None) -> None:
        self.source = source
        self.warm = warm
        self._version = 0
        self.policy = policy
        self.cfg = cfg
        self.n_arms = int(source.n_arms)
        self.on_round = on_round
        self.progress = progress
        self.actor_options = dict(actor_options or {})
        self.workers: list = []
        self.subsets: list = []
        self.subset_arms: list = []
        self.coordinator = None
        self.pool: SamplePool | None = None
        self._source_ref = None
        self._policy_ref = None
        self.timing = _Timing()
        self.setup_s = 0.0
        self._bar = None
        self._policy_states: list = []
        self._subset_resubmitted: list = []
        self._leaders = None
        self._sub_batch = 0

    # -- set-up and tear-down ---------------------------------------------
    def _options(self, role: str, base: dict) -> dict:
        opts = dict(base)
        opts.update(self.actor_options.get(role, {}))
        return opts

    def setup(self) -> None:
        """Put the source in the object store once, start (or reuse) and load the actors."""
        t0 = time.perf_counter()
        cfg = self.cfg
        warm = self.warm
        self._source_ref = ray.put(self.source)
        self.workers, self._version = _acquire_workers(warm, cfg.workers,
                                                       self.actor_options.get("worker"))
        loads = [w.load.remote(self._source_ref, self._version) for w in self.workers]
        self.pool = SamplePool(self.workers, self._source_ref, self._version,
                               max_in_flight_per_worker=cfg.max_in_flight_per_worker,
                               recovery_timeout_s=cfg.recovery_timeout_s)
        stop = self._main_stopping()
        if warm is not None:
            self.coordinator = warm.coordinator_for(self.actor_options.get("coordinator"))
            ready = [self.coordinator.reset.remote(self.n_arms, stop, cfg.seed)]
        else:
            self.coordinator = _new_coordinator(self.actor_options.get("coordinator"),
                                                self.n_arms, stop, cfg.seed)
            ready = []
        warmups = [w.warmup.remote() for w in self.workers]
        if cfg.scheme == "split":
            self._start_subsets()
        else:
            self._warm_policy()
        self._wait_ready(loads + ready + warmups + [self.coordinator.start.remote()],
                         "actors to start")
        self.setup_s = time.perf_counter() - t0

    def _warm_policy(self) -> None:
        # The first draw loads the policy's numba kernels (seconds in a fresh
        # process); do it on a throw-away copy so it is not charged to the plan.
        pol = copy.copy(self.policy)
        n = min(2, self.n_arms)
        pol.reset(n, 10)
        pol.select(BetaPosterior(n), np.random.default_rng(0), 1)

    def _wait_ready(self, refs: list, what: str) -> list:
        _, pending = ray.wait(refs, num_returns=len(refs), timeout=self.cfg.setup_timeout_s)
        if pending:
            raise ClusterError(f"timed out after {self.cfg.setup_timeout_s:.0f} s waiting for "
                               f"{what} ({len(pending)} of {len(refs)} not ready; are "
                               f"{self.cfg.workers} CPUs free?)")
        try:
            return ray.get(refs)
        except SYSTEM_FAILURES as exc:
            raise ClusterError(f"{what} failed: {type(exc).__name__}") from None

    def _contest_total(self) -> int:
        cfg = self.cfg
        m = cfg.arms_per_round
        if cfg.scheme != "split" or m == 1 or cfg.contest_fraction == 0:
            return 0
        per = max(1, int(round(cfg.contest_fraction * cfg.max_pulls / m)))
        total = per * m
        # The main phase must still give every subset a pull.
        return total if cfg.max_pulls - total >= m else 0

    def _main_budget(self) -> int:
        return self.cfg.max_pulls - self._contest_total()

    def _main_stopping(self):
        return build_stopping(self._main_budget(), self.cfg.epsilon, self.cfg.rule)

    def _subset_config(self, s: int) -> dict:
        cfg = self.cfg
        m, w = len(self.subset_arms), len(self.workers)
        share = [i for i in range(w) if i % m == s] if w >= m else [s % w]
        return {"plan": self._version, "subset_id": s, "arms": self.subset_arms[s],
                "seed": cfg.seed, "budget": max(1, self._main_budget() // m),
                "workers": self.workers, "preferred": share, "source": self._source_ref,
                "source_version": self._version, "sub_batch": self._sub_batch,
                "min_batch_s": cfg.min_batch_s,
                "max_in_flight_per_worker": cfg.max_in_flight_per_worker,
                "recovery_timeout_s": cfg.recovery_timeout_s, "alpha0": 1.0, "beta0": 1.0}

    def _start_subsets(self) -> None:
        cfg = self.cfg
        m = cfg.arms_per_round
        rng = np.random.default_rng([cfg.seed & _M32, _TAG_SPLIT])
        # A policy may draw its own subsets (the correlated ones keep kernel
        # neighbours together); otherwise they are uniformly random.
        split = getattr(self.policy, "split_arms", None)
        parts = (split(m, rng) if split is not None
                 else np.array_split(rng.permutation(self.n_arms), m))
        self.subset_arms = [np.sort(a).astype(np.int64) for a in parts]
        self._sub_batch = cfg.sub_batch_for(max(a.size for a in self.subset_arms))
        self._policy_ref = ray.put(self.policy)
        if self.warm is not None:
            self.subsets = self.warm.subsets_for(m, self.actor_options.get("subset"))
        else:
            self.subsets = _new_subsets(m, self.actor_options.get("subset"))
        self._wait_ready([
            sub.restore.remote(0, self._subset_config(s), self._policy_ref,
                               (np.ones(a.size), np.ones(a.size)), None)
            for s, (sub, a) in enumerate(zip(self.subsets, self.subset_arms, strict=True))
        ], "arm-subset actors")

    def teardown(self) -> None:
        """Kill every actor this plan started (warm actors are kept for the next plan)."""
        if self.warm is None:
            _kill([*self.subsets, *self.workers, self.coordinator])
        self.subsets, self.workers, self.coordinator = [], [], None
        self._source_ref = self._policy_ref = None

    def actor_nodes(self) -> dict:
        """Node id of every actor: ``{"workers": [...], "subsets": [...], "coordinator": id}``."""
        refs = [a.node_id.remote() for a in self.workers + self.subsets]
        ids = ray.get(refs + [self.coordinator.node_id.remote()], timeout=60)
        nw = len(self.workers)
        return {"workers": ids[:nw], "subsets": ids[nw:-1], "coordinator": ids[-1]}

    # -- shared helpers ------------------------------------------------------
    def _hook(self, round_index: int) -> None:
        if self.on_round is not None:
            self.on_round(self, round_index)

    def _sync(self, round_index: int, updates: list, leaders, check: bool = True):
        t0 = time.perf_counter()
        ref = self.coordinator.sync.remote(round_index, updates, leaders, check)
        self.timing.coord_submit_s += time.perf_counter() - t0
        self.timing.syncs += 1
        return ref

    def _coordinator_get(self, ref):
        try:
            return ray.get(ref)
        except SYSTEM_FAILURES as exc:
            raise ClusterError(f"the coordinator actor failed: {type(exc).__name__}") from None

    def _verdict(self, ref) -> dict:
        t0 = time.perf_counter()
        v = self._coordinator_get(ref)
        self.timing.coord_wait_s += time.perf_counter() - t0
        if self._bar is not None:
            self._bar.update(v["pulls"] - self._bar.n)
            self._bar.set_postfix(best=v["best"], p_f=f"{v['mean']:.3f}", refresh=False)
        return v

    # -- batch scheme --------------------------------------------------------
    def _run_batch(self) -> None:
        cfg, k_arms = self.cfg, self.n_arms
        m, budget = cfg.arms_per_round, cfg.max_pulls
        policy = self.policy
        policy.reset(k_arms, budget)
        post = BetaPosterior(k_arms)
        counts = np.zeros(k_arms, dtype=np.int64)
        rng = np.random.default_rng([cfg.seed & _M32, _TAG_POLICY])
        sync_every = cfg.sync_every or max(1, -(-_SYNC_PULLS // m))
        plain = _plain_recommend(policy)
        n_w = len(self.workers)
        inflight: deque = deque()
        verdicts: deque = deque()
        unsynced: list = []
        assigned = r = done_rounds = 0
        stopping = False
        pc = time.perf_counter
        while True:
            while not stopping and len(inflight) < cfg.rounds_in_flight and assigned < budget:
                t0 = pc()
                k = min(m, budget - assigned)
                mb = policy.max_batch(post)
                if mb > 1:
                    k = min(k, mb)
                arms = np.asarray(policy.select(post, rng, k), dtype=np.int64)
                j = assign_pull_indices(counts, arms)
                inflight.append((r, arms, self.pool.submit_split((r,), arms, j, n_w,
                                                                 cfg.min_batch_s)))
                assigned += int(arms.size)
                self.timing.decide_s += pc() - t0
                self._hook(r)
                r += 1
            if not inflight:
                break
            rr, arms, pieces = inflight.popleft()
            rewards = self.pool.gather_split(pieces)
            t0 = pc()
            post.update(arms, rewards)
            policy.observe(arms, rewards, post)
            # One update per round: the coordinator applies each key once.
            unsynced.append(((rr,), compact_indices(arms), rewards))
            done_rounds += 1
            last = not inflight and (stopping or assigned >= budget)
            if done_rounds % sync_every and not last:
                self.timing.decide_s += pc() - t0
                continue
            leaders = None
            if not plain:
                rrng = np.random.default_rng([cfg.seed & _M32, _TAG_RECOMMEND, rr])
                leaders = np.array([policy.recommend(post, rrng)], dtype=np.int64)
            self.timing.decide_s += pc() - t0
            verdicts.append(self._sync(rr, unsynced, leaders))
            unsynced = []
            # Act on the previous sync's verdict: the rounds in flight when a rule
            # fires are then fixed by the round sequence, not by timing.
            if len(verdicts) >= 2 and self._verdict(verdicts.popleft())["stop"]:
                stopping = True
        self.timing.rounds = done_rounds
        while verdicts:
            self._verdict(verdicts.popleft())

    # -- split scheme --------------------------------------------------------
    def _round_sizes(self, n_total: int) -> list[int]:
        m = len(self.subsets)
        base, extra = divmod(n_total, m)
        return [base + (1 if s < extra else 0) for s in range(m)]

    def _submit_split_round(self, r: int, sizes: list[int]) -> dict:
        refs = {}
        for s, sub in enumerate(self.subsets):
            if sizes[s] > 0:
                refs[sub.run_round.remote(r, sizes[s])] = s
        self._hook(r)
        return refs

    def _collect_split_round(self, r: int, refs: dict, sizes: list[int]) -> dict:
        """Results of round ``r`` by subset, restoring and re-running failed subsets."""
        cfg = self.cfg
        results: dict = {}
        waiting = dict(refs)
        retry_at: dict = {}
        first_failure: dict = {}
        while waiting or retry_at:
            now = time.monotonic()
            for s, when in list(retry_at.items()):
                if now >= when:
                    del retry_at[s]
                    waiting[self._restore_and_run(s, r, sizes[s])] = s
            if not waiting:
                time.sleep(0.05)
                continue
            ready, _ = ray.wait(list(waiting), num_returns=1, timeout=0.2)
            for ref in ready:
                s = waiting.pop(ref)
                try:
                    res = ray.get(ref)
                except (StaleStateError, *SYSTEM_FAILURES) as exc:
                    t_fail = first_failure.setdefault(s, time.monotonic())
                    if time.monotonic() - t_fail > cfg.recovery_timeout_s:
                        raise ClusterError(f"arm-subset actor {s} did not recover within "
                                           f"{cfg.recovery_timeout_s:.0f} s "
                                           f"({type(exc).__name__})") from None
                    if isinstance(exc, StaleStateError):
                        # A restore that failed for want of the coordinator's
                        # checkpoint would loop here; make that failure loud.
                        self._coordinator_get(self.coordinator.node_id.remote())
                    else:
                        self.timing.failures.append(f"subset {s}: {type(exc).__name__}")
                    retry_at[s] = time.monotonic() + (
                        0.0 if isinstance(exc, StaleStateError) else 0.2)
                    continue
                results[s] = res
        return results

    def _restore_and_run(self, s: int, r: int, n: int):
        sub = self.subsets[s]
        self.timing.restores += 1
        state = self.coordinator.slice.remote(self.subset_arms[s])
        sub.restore.remote(r, self._subset_config(s), self._policy_ref, state,
                           self._policy_states[s])
        return sub.run_round.remote(r, n)

    def _run_split(self) -> None:
        cfg = self.cfg
        m = len(self.subsets)
        main_budget = self._main_budget()
        per_round = cfg.round_pulls or max(2 * m * self._sub_batch, main_budget // 100)
        per_round = max(m, min(per_round, main_budget))
        counts = np.zeros(self.n_arms, dtype=np.int64)
        self._policy_states = [None] * m
        self._subset_resubmitted = [0] * m
        leaders = np.zeros(m, dtype=np.int64)
        assigned = 0
        stop = False
        r = 0
        sizes = self._round_sizes(min(per_round, main_budget))
        pending = self._submit_split_round(0, sizes)
        previous = None
        pc = time.perf_counter
        while pending is not None:
            results = self._collect_split_round(r, pending, sizes)
            t0 = pc()
            updates = []
            for s in sorted(results):
                res = results[s]
                counts += np.bincount(res["arms"], minlength=self.n_arms)
                assigned += int(res["arms"].size)
                leaders[s] = res["leader"]
                self._policy_states[s] = res["policy_state"]
                self.timing.subset_decide_s += res["decide_s"]
                self.timing.subset_steps += res["steps"]
                self._subset_resubmitted[s] = int(res["resubmitted"])
                updates.append(((r, s), compact_indices(res["arms"]), res["rewards"]))
            self.timing.decide_s += pc() - t0
            vref = self._sync(r, updates, leaders.copy())
            self.timing.rounds += 1
            # Act on the previous round's verdict (it had a whole round to
            # arrive): one round runs after the one where a rule fired, always.
            if previous is not None and self._verdict(previous)["stop"]:
                stop = True
            previous = vref
            pending = None
            if not stop and assigned < main_budget:
                sizes = self._round_sizes(min(per_round, main_budget - assigned))
                pending = self._submit_split_round(r + 1, sizes)
            r += 1
        self._verdict(previous)
        self._contest(r, leaders, counts)

    def _contest(self, r: int, leaders: np.ndarray, counts: np.ndarray) -> None:
        total = self._contest_total()
        if total == 0:
            return
        per = total // leaders.size
        arms = np.repeat(leaders, per)
        j = assign_pull_indices(counts, arms)
        pieces = self.pool.submit_split(("contest",), arms, j, len(self.workers),
                                        self.cfg.min_batch_s)
        rewards = self.pool.gather_split(pieces)
        updates = [(("contest",), compact_indices(arms), rewards)]
        self._verdict(self._sync(r, updates, leaders.copy(), check=False))
        self._leaders = leaders.copy()

    # -- the whole run -------------------------------------------------------
    def run(self) -> PlanResult:
        """Run the plan (after :meth:`setup`) and return its result."""
        cfg = self.cfg
        self._leaders = None
        if self.progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=cfg.max_pulls, unit="pull", leave=False,
                             desc=f"{self.policy.name} ({cfg.scheme})")
        t0 = time.perf_counter()
        try:
            if cfg.scheme == "batch":
                self._run_batch()
            else:
                self._run_split()
            final = self._coordinator_get(self.coordinator.result.remote())
        finally:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
        wall = time.perf_counter() - t0
        stats = ray.get([w.stats.remote() for w in self.workers])
        return self._result(final, wall, stats)

    def _result(self, final: dict, wall: float, stats: list) -> PlanResult:
        cfg, tm = self.cfg, self.timing
        best = int(final["best"])
        grasp = None
        problem = getattr(self.source, "problem", None)
        if problem is not None and hasattr(problem, "candidates"):
            grasp = grasp_geometry(problem, best)
        pool = self.pool.stats
        sampling = sum(float(s["compute_s"]) for s in stats)
        extra = {
            "scheme": cfg.scheme, "workers": cfg.workers, "arms_per_round": cfg.arms_per_round,
            "rounds": tm.rounds, "syncs": tm.syncs,
            "rounds_in_flight": cfg.rounds_in_flight if cfg.scheme == "batch" else 1,
            "coordinator_busy_ms_per_sync": 1e3 * final["busy_s"] / max(1, tm.syncs),
            "coordinator_overhead_ms_per_round": 1e3 * (
                tm.coord_wait_s + tm.coord_submit_s) / max(1, tm.rounds),
            "setup_s": self.setup_s,
            "samples_evaluated": int(round(final["counted"])),
            "updates_applied": int(final["updates"]),
            "posterior_sha256": final["posterior_sha256"],
            "duplicates_ignored": int(final["duplicates"]),
            "resubmitted_batches": pool.resubmitted + sum(self._subset_resubmitted),
            "worker_failures": list(pool.failures) + list(tm.failures),
            "subset_restores": tm.restores,
            "worker_samples": [int(s["samples"]) for s in stats],
            "worker_compute_s": [float(s["compute_s"]) for s in stats],
            "stop_round": final["stop_round"],
            "best_arm_pulls": int(final["best_pulls"]),
        }
        if cfg.scheme == "split":
            extra.update(subsets=len(self.subsets), subset_sizes=[a.size for a in self.subset_arms],
                         contest_pulls=self._contest_total(),
                         leaders=None if self._leaders is None else self._leaders.tolist(),
                         subset_decide_s=tm.subset_decide_s, subset_steps=tm.subset_steps,
                         sub_batch=self._sub_batch)
        return PlanResult(
            best_arm=best, p_f=float(final["mean"]), ci_low=float(final["ci_low"]),
            ci_high=float(final["ci_high"]), pulls=int(final["pulls"]), wall_s=float(wall),
            decision_s=float(tm.decide_s + tm.subset_decide_s), sampling_s=float(sampling),
            policy=self.policy.name, seed=int(cfg.seed),
            stop_reason=final["stop"] or "budget", trace=final["trace"], grasp=grasp,
            extra=extra,
        )


def plan_distributed(problem, policy: str | Policy = "thompson", *, scheme: str = "batch",
                     workers: int = 2, arms_per_round: int = 8, max_pulls: int = 10_000,
                     epsilon: float | None = None, rule: str = "interval", seed: int = 0,
                     address: str | None = None, crn: bool = True, gamma: float = 0.98,
                     progress: bool = False, source=None,
                     on_round: Callable[[DistributedPlan, int], None] | None = None,
                     actor_options: dict | None = None, actors: WarmActors | None = None,
                     **options) -> PlanResult:
    """Plan a grasp on a Ray cluster.

    Parameters
    ----------
    problem : GraspProblem or reward source
        A grasp problem (its ``sampler(seed, crn=crn)`` is used) or any source
        with ``n_arms`` and ``pull(arms, pulls)``, e.g.
        :class:`~mabgrasp.bandits.BernoulliArms`.
    policy : str or Policy
        Policy name (``mabgrasp.bandits.POLICY_NAMES``) or object.
    scheme : {"batch", "split"}
        See the module docstring.
    workers : int
        Sample-worker actors, ``>= 1`` (``num_cpus=1`` each).
    arms_per_round : int
        ``M``: arms per round (batch) or subsets (split), ``1 <= M <= K``.
    max_pulls : int
        Pull budget (the split scheme's contest included).
    epsilon, rule
        Also stop by Eq. 5 (``"interval"``) or ``"separation"`` at width epsilon.
    seed : int
        Same seed, scheme and worker count: same result.
    address : str, optional
        Ray cluster to join; default: reuse this process's Ray connection or
        start a local instance (shut down again afterwards).
    crn : bool
        Common random numbers in the grasp sampler.
    gamma : float
        Gittins discount (``policy="gittins"``).
    progress : bool
        tqdm progress bar.
    source : reward source, optional
        Use this instead of ``problem``'s sampler.
    on_round : callable, optional
        ``on_round(plan, round)`` after each round is submitted (monitoring).
    actor_options : dict, optional
        Extra Ray options by role: ``{"worker": {...}, "subset": {...},
        "coordinator": {...}}`` (e.g. custom ``resources``).
    actors : WarmActors, optional
        Reuse these actors (and leave them running) instead of starting new ones.
    **options
        Further :class:`DistributedConfig` fields (``rounds_in_flight``,
        ``sync_every``, ``round_pulls``, ``sub_batch``, ``contest_fraction``, ...).

    Returns
    -------
    PlanResult
        ``wall_s`` is the planning loop only; Ray start-up and actor set-up are
        in ``extra["ray_startup_s"]`` and ``extra["setup_s"]``.

    Raises
    ------
    ConfigError
        Bad parameters (checked before Ray is touched).
    ClusterError
        The cluster is unreachable or cannot host the actors; nothing is left
        running.
    """
    cfg = DistributedConfig(scheme=scheme, workers=workers, arms_per_round=arms_per_round,
                            max_pulls=max_pulls, epsilon=epsilon, rule=rule, seed=seed, **options)
    src = resolve_source(problem, seed=seed, crn=crn, source=source)
    cfg.check_arms(int(src.n_arms))
    pol = _make_policy(policy, gamma)
    # Prepared here once, so tables (Gittins') load in the driver and travel with
    # the policy, instead of each actor looking for a disk cache other nodes lack.
    pol.prepare(PolicyContext.for_source(src, cfg.max_pulls, seed=seed))
    _check_warm(actors)
    session = connect(address)
    run = None
    try:
        _check_capacity(cfg.workers)
        run = DistributedPlan(src, pol, cfg, on_round=on_round, progress=progress,
                              actor_options=actor_options, warm=actors)
        run.setup()
        result = run.run()
    finally:
        if run is not None:
            run.teardown()
        session.shutdown()
    result.extra["ray_startup_s"] = session.startup_s
    result.extra["ray_started"] = session.started
    return result


def _check_warm(actors: WarmActors | None) -> None:
    if actors is not None and not ray.is_initialized():
        # A plan that starts Ray also stops it, and the warm actors with it.
        raise ConfigError("warm actors need a Ray connection that outlives the plan: "
                          "use them inside ray_session() (or after ray.init())")


def _check_capacity(workers: int) -> None:
    cpus = float(ray.cluster_resources().get("CPU", 0.0))
    if cpus < workers:
        raise ClusterError(f"the Ray cluster has {cpus:g} CPUs; {workers} sample workers "
                           f"need {workers} (one each)")


@dataclass(frozen=True)
class DistributedBruteForce(BruteForce):
    """:class:`~mabgrasp.sampler.BruteForce` plus how the pool computed it.

    Attributes
    ----------
    extra : dict
        ``wall_s`` (evaluation only), ``ray_startup_s``, ``setup_s``,
        ``workers``, ``batches``, ``samples``, ``worker_compute_s`` (list),
        ``resubmitted_batches``.
    """

    extra: dict = field(default_factory=dict, repr=False)


def brute_force_distributed(problem, n_samples: int, workers: int = 2, seed: int = 0, *,
                            crn: bool = True, start: int = 0, arms=None,
                            address: str | None = None, source=None,
                            target_batch_samples: int = 16384,
                            actor_options: dict | None = None,
                            actors: WarmActors | None = None) -> DistributedBruteForce:
    """Monte-Carlo P_F of every arm from ``n_samples`` pulls each, on the pool.

    Batches are blocks of 32 consecutive pull indices (the sampler's shape-sample
    block, so two workers rarely sample the same shapes) times all the arms, or
    a slice of them of about ``target_batch_samples`` pairs when there are many;
    at most two per worker are in flight. The estimates equal
    ``problem.sampler(seed).brute_force(...)``.

    Parameters
    ----------
    problem : GraspProblem or reward source
    n_samples : int
        Pulls per arm: indices ``start .. start + n_samples - 1``.
    workers : int
    seed : int
    crn, start, arms
        As for :meth:`~mabgrasp.sampler.RewardSampler.brute_force`.
    address : str, optional
    source : reward source, optional
    target_batch_samples : int
    actor_options : dict, optional
        ``{"worker": {...}}`` extra Ray options.
    actors : WarmActors, optional
        Reuse these workers.

    Returns
    -------
    DistributedBruteForce
    """
    n_samples = check_int("n_samples", n_samples, 1)
    workers = check_int("workers", workers, 1)
    start = check_int("start", start, 0)
    target_batch_samples = check_int("target_batch_samples", target_batch_samples, 1)
    src = resolve_source(problem, seed=seed, crn=crn, source=source)
    k = int(src.n_arms)
    arms = np.arange(k, dtype=np.int64) if arms is None else np.asarray(arms, dtype=np.int64)
    if arms.ndim != 1 or arms.size == 0 or arms.min() < 0 or arms.max() >= k:
        raise ConfigError(f"arms must be a non-empty (m,) array of indices in [0, {k})")
    n = n_samples
    block = 32
    # Whole arm ranges per batch when that is at most a few targets: a batch
    # then samples each of its 32 shapes once, where split arm ranges on two
    # workers would sample them twice.
    per_arm_chunk = (arms.size if arms.size * block <= 4 * target_batch_samples
                     else max(1, target_batch_samples // block))
    batches = []
    for j0 in range(0, n, block):
        js = np.arange(j0, min(n, j0 + block), dtype=np.int64) + int(start)
        for a0 in range(0, arms.size, per_arm_chunk):
            batches.append(((j0, a0), arms[a0:a0 + per_arm_chunk], js))
    _check_warm(actors)
    session = connect(address)
    handles: list = []
    try:
        _check_capacity(workers)
        t0 = time.perf_counter()
        ref = ray.put(src)
        handles, version = _acquire_workers(actors, workers,
                                            (actor_options or {}).get("worker"))
        pool = SamplePool(handles, ref, version, load=True)
        ray.get([h.warmup.remote() for h in handles], timeout=300)
        setup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        parts = pool.map(batches, grid=True)
        out = np.empty((arms.size, n), dtype=bool)
        for (key, a, js), part in zip(batches, parts, strict=True):
            j0, a0 = key
            out[a0:a0 + a.size, j0:j0 + js.size] = part > 0
        wall = time.perf_counter() - t1
        stats = ray.get([h.stats.remote() for h in handles])
    finally:
        if actors is None:
            _kill(handles)
        session.shutdown()
    p = out.mean(axis=1)
    return DistributedBruteForce(
        p_f=p, std_err=np.sqrt(p * (1 - p) / n), n_samples=n,
        extra={"wall_s": wall, "ray_startup_s": session.startup_s, "setup_s": setup_s,
               "workers": workers, "batches": len(batches), "samples": int(out.size),
               "worker_compute_s": [float(s["compute_s"]) for s in stats],
               "worker_samples": [int(s["samples"]) for s in stats],
               "resubmitted_batches": pool.stats.resubmitted})
