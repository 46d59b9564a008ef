"""The distributed planner (driver side): :func:`plan_distributed`, a thin
facade over the package's rooms: :mod:`~mabgrasp.distributed.settings` (settings),
:mod:`~mabgrasp.distributed.actors` (actor lifecycle), :mod:`~mabgrasp.distributed.batch`
and :mod:`~mabgrasp.distributed.split` (the two schemes' loops),
:mod:`~mabgrasp.distributed.brute_force`, and the actors themselves
(:mod:`~mabgrasp.distributed.workers`) and the coordinator
(:mod:`~mabgrasp.distributed.coordinator`). A scheme is an object behind the
:class:`~mabgrasp.distributed.scheme.Scheme` interface; this module picks it by
name and never asks which one it runs.

Two schemes share one coordinator, in the driver:

``batch``
    One policy, in this process, draws ``M = arms_per_round`` arms per round
    (``select(posterior, rng, k=M)``: batch Thompson, top-two Thompson, Gittins
    top-M, uniform). The pool evaluates the round; the posterior is updated with
    all ``M`` rewards. To hide the round trip, ``rounds_in_flight`` rounds are
    pipelined: round ``r`` is drawn from the posterior after rounds ``< r -
    rounds_in_flight + 1`` (1 gives the plain batch law). The policy draws from
    the coordinator's posterior itself; every ``sync_every`` rounds the
    coordinator checks the stopping rules.
``split``
    The arms are divided into ``M`` disjoint random subsets (Glazebrook &
    Wilkinson's split for parallel Gittins), hosted on ``min(M, workers)``
    worker actors. Each :class:`SubsetActor` runs its own policy on its
    subset and samples its own arms; after every round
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

Fault tolerance: the coordinator holds the one posterior, in the driver, and
applies each batch once by its key. Workers restart (``max_restarts``); lost
batches are re-sent with the same ``(arm, pull)`` indices; the subsets of a
restarted host are re-sent their checkpoints and re-run the round.

Resources: every actor that computes is a worker reserving one CPU
(``num_cpus=1``) in a bundle of a placement group reserved whole before the
workers start (:mod:`~mabgrasp.distributed.placement`), so Ray never places
more of them on a node than it has CPUs, and a cluster too small or too busy
gives a :class:`~mabgrasp.errors.PlacementError` instead of a plan that
waits for CPUs with half its workers started. The coordinator is not an
actor. It was one (``num_cpus=0``, pinned to the driver's node, called by
the driver only), and measured against the same object in the driver (fish,
K = 1000, Thompson, 10,000 pulls, 2 workers, seed 0, six interleaved runs
each, identical posterior digests; medians): batch M = 8, 5.05 s against
3.76 s of plan wall time (0.85-1.8 ms against 0.05-0.07 ms of driver time a
round); split M = 2, 0.79 s against 0.37 s. Its round trip earned nothing.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping

import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.registry import build_policy
from mabgrasp.distributed.actors import WarmActors, check_warm
from mabgrasp.distributed.batch import BatchScheme
from mabgrasp.distributed.brute_force import DistributedBruteForce, brute_force_distributed
from mabgrasp.distributed.coordinator import Coordinator, Verdict
from mabgrasp.distributed.placement import worker_bundle
from mabgrasp.distributed.ray_helpers import node_id
from mabgrasp.distributed.scheme import PlanContext, Scheme, Timing
from mabgrasp.distributed.session import connect
from mabgrasp.distributed.settings import DistributedConfig, resolve_source
from mabgrasp.distributed.split import SplitScheme
from mabgrasp.errors import check_int
from mabgrasp.models.contract import model_of
from mabgrasp.planning.planner import build_stopping
from mabgrasp.planning.result import PlanResult
from mabgrasp.planning.verify import check_fresh, verify

__all__ = [
    "DistributedConfig",
    "DistributedPlan",
    "DistributedBruteForce",
    "WarmActors",
    "plan_distributed",
    "brute_force_distributed",
    "resolve_source",
]

#: The schemes by name (``DistributedConfig.scheme``).
SCHEMES: dict[str, Callable[[DistributedConfig], Scheme]] = {
    "batch": BatchScheme,
    "split": SplitScheme,
}


class DistributedPlan:
    """One distributed plan: its scheme, its coordinator and its result.

    Created and run by :func:`plan_distributed`; the ``on_round`` hook receives
    it, so callers can watch a running plan (``coordinator.progress()``) or, in
    tests, kill the node of an actor (:meth:`actor_nodes`).

    Attributes
    ----------
    scheme : Scheme
        The batch or split scheme (its actors and loop).
    coordinator : Coordinator
        The global posterior, best arm, stopping rules and trace (in this process).
    """

    def __init__(
        self,
        source,
        policy: Policy,
        cfg: DistributedConfig,
        *,
        on_round: Callable[[DistributedPlan, int], None] | None = None,
        progress: bool = False,
        actor_options: dict | None = None,
        warm: WarmActors | None = None,
    ) -> None:
        self.source = source
        self.policy = policy
        self.cfg = cfg
        self.warm = warm
        # The plan's own pool when it has no warm one: closed by teardown.
        self.pool = warm if warm is not None else WarmActors()
        self.on_round = on_round
        self.progress = progress
        self.actor_options = dict(actor_options or {})
        self.scheme: Scheme = SCHEMES[cfg.scheme](cfg)
        stop = build_stopping(cfg.max_pulls - self.scheme.contest_pulls(), cfg.epsilon, cfg.rule)
        self.coordinator = Coordinator(int(source.n_arms), stop, cfg.seed)
        self.timing = Timing()
        self.setup_s = 0.0
        self.ctx: PlanContext | None = None
        self._bar = None

    @property
    def actors(self) -> list:
        """Handles of the worker actors this plan uses."""
        return self.scheme.actors()

    def setup(self) -> None:
        """Put the source in the object store once; start (or reuse) and configure the actors."""
        t0 = time.perf_counter()
        self.ctx = PlanContext(
            source=self.source,
            source_ref=ray.put(self.source),
            policy=self.policy,
            cfg=self.cfg,
            coordinator=self.coordinator,
            pool=self.pool,
            actor_options=self.actor_options,
            on_round=self._hook,
            on_verdict=self._show,
            timing=self.timing,
        )
        self.ctx.wait_ready(self.scheme.start(self.ctx), "actors to start")
        self.coordinator.start()
        self.setup_s = time.perf_counter() - t0

    def teardown(self) -> None:
        """Kill every actor this plan started and remove their placement groups
        (warm actors and theirs are kept for the next plan)."""
        if self.warm is None:
            self.pool.close()
        self.ctx = None

    def actor_nodes(self) -> dict:
        """Node id of every actor: ``{"workers": [...], "subsets": [...], "coordinator": id}``
        (the coordinator's is the driver's)."""
        return {**self.scheme.nodes(), "coordinator": node_id()}

    def _hook(self, round_index: int) -> None:
        if self.on_round is not None:
            self.on_round(self, round_index)

    def _show(self, v: Verdict) -> None:
        if self._bar is not None:
            self._bar.update(v.pulls - self._bar.n)
            self._bar.set_postfix(best=v.best, p_f=f"{v.mean:.3f}", refresh=False)

    def run(self) -> PlanResult:
        """Run the plan (after :meth:`setup`) and return its result."""
        cfg = self.cfg
        if self.progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=cfg.max_pulls,
                unit="pull",
                leave=False,
                desc=f"{self.policy.name} ({cfg.scheme})",
            )
        t0 = time.perf_counter()
        try:
            self.scheme.run(self.ctx)
            final = self.coordinator.result()
        finally:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
        wall = time.perf_counter() - t0
        return self._result(final, wall)

    def _result(self, final: dict, wall: float) -> PlanResult:
        cfg, tm = self.cfg, self.timing
        report = self.scheme.report(self.ctx)
        best = int(final["best"])
        model = model_of(self.source)
        grasp = model.grasp(best) if model is not None else None
        extra = {
            "scheme": cfg.scheme,
            "workers": cfg.workers,
            "arms_per_round": cfg.arms_per_round,
            "rounds": tm.rounds,
            "syncs": tm.syncs,
            "rounds_in_flight": cfg.rounds_in_flight,
            "coordinator_busy_ms_per_sync": 1e3 * final["busy_s"] / max(1, tm.syncs),
            "coordinator_overhead_ms_per_round": 1e3 * tm.coord_s / max(1, tm.rounds),
            "setup_s": self.setup_s,
            "samples_evaluated": int(round(final["counted"])),
            "updates_applied": int(final["updates"]),
            "posterior_sha256": final["posterior_sha256"],
            "duplicates_ignored": int(final["duplicates"]),
            "resubmitted_batches": 0,
            "subset_restores": 0,
            "worker_samples": report.worker_samples,
            "worker_compute_s": report.worker_compute_s,
            "stop_round": final["stop_round"],
            "best_arm_pulls": int(final["best_pulls"]),
        }
        extra.update(report.extra)
        extra["worker_failures"] = list(extra.get("worker_failures", [])) + list(tm.failures)
        return PlanResult(
            best_arm=best,
            p_f=float(final["mean"]),
            ci_low=float(final["ci_low"]),
            ci_high=float(final["ci_high"]),
            pulls=int(final["pulls"]),
            wall_s=float(wall),
            decision_s=float(tm.decide_s + report.decide_s),
            sampling_s=float(report.sampling_s),
            policy=self.policy.name,
            seed=int(cfg.seed),
            stop_reason=final["stop"] or "budget",
            trace=final["trace"],
            grasp=grasp,
            extra=extra,
        )


def plan_distributed(
    problem,
    policy: str | Policy = "thompson",
    *,
    scheme: str = "batch",
    workers: int = 2,
    arms_per_round: int = 8,
    max_pulls: int = 10_000,
    epsilon: float | None = None,
    rule: str = "interval",
    seed: int = 0,
    address: str | None = None,
    crn: bool = True,
    policy_params: Mapping | None = None,
    progress: bool = False,
    source=None,
    on_round: Callable[[DistributedPlan, int], None] | None = None,
    actor_options: dict | None = None,
    actors: WarmActors | None = None,
    verify_pulls: int = 0,
    **options,
) -> PlanResult:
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
        Worker actors, ``>= 1`` (``num_cpus=1`` each): the batch scheme's
        sample workers, or the split scheme's subset hosts (``min(M, workers)``).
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
    policy_params : mapping, optional
        The named policy's own constructor parameters (``{name: value}``),
        checked against its signature
        (:func:`~mabgrasp.bandits.registry.build_policy`, as :func:`mabgrasp.plan`
        and a configured plan build theirs); not with a built policy.
    progress : bool
        tqdm progress bar.
    source : reward source, optional
        Use this instead of ``problem``'s sampler.
    on_round : callable, optional
        ``on_round(plan, round)`` after each round is submitted (monitoring).
    actor_options : dict, optional
        Extra Ray options of the workers a plan creates, by scheme:
        ``{"worker": {...}}`` (batch), ``{"subset": {...}}`` (split), e.g.
        custom ``resources``.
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
        The cluster is unreachable; nothing is left running.
    PlacementError
        The cluster cannot reserve the workers' CPUs: at once when it has too
        few, after ``setup_timeout_s`` when they are busy; nothing is left
        running or reserved.
    """
    cfg = DistributedConfig(
        scheme=scheme,
        workers=workers,
        arms_per_round=arms_per_round,
        max_pulls=max_pulls,
        epsilon=epsilon,
        rule=rule,
        seed=seed,
        **options,
    )
    src = resolve_source(problem, seed=seed, crn=crn, source=source)
    cfg.check_arms(int(src.n_arms))
    verify_pulls = check_int("verify_pulls", verify_pulls, 0)
    if verify_pulls:
        check_fresh(src)  # before Ray: a source that cannot be verified fails first
    pol = build_policy(policy, policy_params or {})
    # Prepared here once, so tables (Gittins') load in the driver and travel with
    # the policy, instead of each actor looking for a disk cache other nodes lack.
    pol.prepare(PolicyContext.for_source(src, cfg.max_pulls, seed=seed))
    for role_options in (actor_options or {}).values():
        worker_bundle(role_options)  # before Ray: bad actor options fail first
    check_warm(actors)
    session = connect(address)
    run = None
    try:
        run = DistributedPlan(
            src,
            pol,
            cfg,
            on_round=on_round,
            progress=progress,
            actor_options=actor_options,
            warm=actors,
        )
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
