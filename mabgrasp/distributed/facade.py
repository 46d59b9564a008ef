"""The distributed planner (driver side): :func:`plan_distributed`, a thin
facade over the package's rooms: :mod:`~mabgrasp.distributed.settings` (settings),
:mod:`~mabgrasp.distributed.actors` (actor lifecycle), :mod:`~mabgrasp.distributed.batch`
and :mod:`~mabgrasp.distributed.split` (the two schemes' loops),
:mod:`~mabgrasp.distributed.brute_force`, and the actors themselves
(:mod:`~mabgrasp.distributed.workers`, :mod:`~mabgrasp.distributed.coordinator`).

Two schemes share one coordinator:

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
    own policy on its subset and samples its own arms; after every round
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

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.registry import make_policy_with
from mabgrasp.bandits.step import warm_up
from mabgrasp.distributed.actors import (
    WarmActors,
    acquire_workers,
    check_capacity,
    check_warm,
    kill_actors,
    new_coordinator,
)
from mabgrasp.distributed.batch import BatchScheme
from mabgrasp.distributed.brute_force import DistributedBruteForce, brute_force_distributed
from mabgrasp.distributed.coordinator import Verdict
from mabgrasp.distributed.sample_pool import SamplePool
from mabgrasp.distributed.session import connect
from mabgrasp.distributed.settings import DistributedConfig, resolve_source
from mabgrasp.distributed.split import SplitScheme
from mabgrasp.distributed.workers import SYSTEM_FAILURES, get_each
from mabgrasp.errors import ClusterError, ConfigError, check_int
from mabgrasp.models.contract import model_of
from mabgrasp.planning.planner import build_stopping
from mabgrasp.planning.result import PlanResult
from mabgrasp.planning.verify import check_fresh, verify

__all__ = ["DistributedConfig", "DistributedPlan", "DistributedBruteForce", "WarmActors",
           "plan_distributed", "brute_force_distributed", "resolve_source"]


def _make_policy(policy: str | Policy, gamma: float) -> Policy:
    if isinstance(policy, Policy):
        return policy
    if not isinstance(policy, str):
        raise ConfigError(f"policy must be a name or a Policy, got {type(policy).__name__}")
    return make_policy_with(policy, {"gamma": gamma})


@dataclass
class _Timing:
    decide_s: float = 0.0
    coord_wait_s: float = 0.0
    coord_submit_s: float = 0.0
    syncs: int = 0
    rounds: int = 0
    restores: int = 0
    subset_decide_s: float = 0.0
    subset_sample_s: float = 0.0
    subset_steps: int = 0
    failures: list = field(default_factory=list)

class DistributedPlan(BatchScheme, SplitScheme):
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
        self._leaders = None
        self._sub_batch = 0

    # -- set-up and tear-down ---------------------------------------------
    def setup(self) -> None:
        """Put the source in the object store once, start (or reuse) and load the actors."""
        t0 = time.perf_counter()
        cfg = self.cfg
        warm = self.warm
        self._source_ref = ray.put(self.source)
        loads = []
        if cfg.scheme == "split":
            # Subsets sample their own arms: no sample pool.
            self._version = warm.next_version() if warm is not None else 0
        else:
            self.workers, self._version = acquire_workers(warm, cfg.workers,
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
            self.coordinator = new_coordinator(self.actor_options.get("coordinator"),
                                                self.n_arms, stop, cfg.seed)
            ready = []
        warmups = [w.warmup.remote() for w in self.workers]
        if cfg.scheme == "split":
            self._start_subsets()
        else:
            warm_up(self.policy, min(2, self.n_arms))
        self._wait_ready(loads + ready + warmups + [self.coordinator.start.remote()],
                         "actors to start")
        self.setup_s = time.perf_counter() - t0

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
    def teardown(self) -> None:
        """Kill every actor this plan started (warm actors are kept for the next plan)."""
        if self.warm is None:
            kill_actors([*self.subsets, *self.workers, self.coordinator])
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

    def _verdict(self, ref) -> Verdict:
        t0 = time.perf_counter()
        v = self._coordinator_get(ref)
        self.timing.coord_wait_s += time.perf_counter() - t0
        if self._bar is not None:
            self._bar.update(v.pulls - self._bar.n)
            self._bar.set_postfix(best=v.best, p_f=f"{v.mean:.3f}", refresh=False)
        return v

    # -- batch scheme --------------------------------------------------------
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
        return self._result(final, wall, self._actor_stats())

    def _actor_stats(self) -> list[dict]:
        """Each worker's and subset's counters, after the plan.

        The answer is already in: an actor whose node is being replaced (a
        restart after the last round, or a live node the health check gave up
        on under load) is asked again until ``recovery_timeout_s``, then
        reported with zero counts rather than failing the finished plan.
        """
        actors = self.workers + self.subsets
        out: list = [None] * len(actors)
        deadline = time.monotonic() + self.cfg.recovery_timeout_s
        while True:
            todo = [i for i, v in enumerate(out) if v is None]
            if not todo:
                return out
            for i, v in zip(todo, get_each([actors[i].stats.remote() for i in todo]),
                            strict=True):
                if not isinstance(v, BaseException):
                    out[i] = v
                elif time.monotonic() > deadline:
                    out[i] = {"samples": 0, "compute_s": 0.0}
                    self.timing.failures.append(f"stats of actor {i}: {type(v).__name__}")
            if any(v is None for v in out):
                time.sleep(0.2)

    def _result(self, final: dict, wall: float, stats: list) -> PlanResult:
        cfg, tm = self.cfg, self.timing
        best = int(final["best"])
        model = model_of(self.source)
        grasp = model.grasp(best) if model is not None else None
        pool_resubmitted = self.pool.stats.resubmitted if self.pool is not None else 0
        pool_failures = list(self.pool.stats.failures) if self.pool is not None else []
        nw = len(self.workers)
        sampling = sum(float(s["compute_s"]) for s in stats[:nw]) + tm.subset_sample_s
        extra = {
            "scheme": cfg.scheme, "workers": cfg.workers, "arms_per_round": cfg.arms_per_round,
            "rounds": tm.rounds, "syncs": tm.syncs,
            "rounds_in_flight": cfg.rounds_in_flight,
            "coordinator_busy_ms_per_sync": 1e3 * final["busy_s"] / max(1, tm.syncs),
            "coordinator_overhead_ms_per_round": 1e3 * (
                tm.coord_wait_s + tm.coord_submit_s) / max(1, tm.rounds),
            "setup_s": self.setup_s,
            "samples_evaluated": int(round(final["counted"])),
            "updates_applied": int(final["updates"]),
            "posterior_sha256": final["posterior_sha256"],
            "duplicates_ignored": int(final["duplicates"]),
            "resubmitted_batches": pool_resubmitted,
            "worker_failures": pool_failures + list(tm.failures),
            "subset_restores": tm.restores,
            "worker_samples": [int(s["samples"]) for s in stats[:nw]],
            "worker_compute_s": [float(s["compute_s"]) for s in stats[:nw]],
            "stop_round": final["stop_round"],
            "best_arm_pulls": int(final["best_pulls"]),
        }
        if cfg.scheme == "split":
            extra.update(subsets=len(self.subsets), subset_sizes=[a.size for a in self.subset_arms],
                         contest_pulls=self._contest_total(),
                         leaders=None if self._leaders is None else self._leaders.tolist(),
                         subset_decide_s=tm.subset_decide_s, subset_steps=tm.subset_steps,
                         subset_sample_s=tm.subset_sample_s,
                         subset_samples=[int(s["samples"]) for s in stats[nw:]],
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
                     verify_pulls: int = 0, **options) -> PlanResult:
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
    verify_pulls : int
        After the plan, this many fresh samples of the returned grasp, in this
        process, give ``result.verified`` (:func:`mabgrasp.planning.verify.verify`;
        default 0: none). Not counted in ``pulls``.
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
    verify_pulls = check_int("verify_pulls", verify_pulls, 0)
    if verify_pulls:
        check_fresh(src)  # before Ray: a source that cannot be verified fails first
    pol = _make_policy(policy, gamma)
    # Prepared here once, so tables (Gittins') load in the driver and travel with
    # the policy, instead of each actor looking for a disk cache other nodes lack.
    pol.prepare(PolicyContext.for_source(src, cfg.max_pulls, seed=seed))
    check_warm(actors)
    session = connect(address)
    run = None
    try:
        if cfg.scheme == "batch":
            check_capacity(cfg.workers)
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
    if verify_pulls:
        result.verified = verify(src, result.best_arm, verify_pulls)
    return result
