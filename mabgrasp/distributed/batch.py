"""The batch scheme: one policy in the driver draws ``M`` arms a round; the
sample pool evaluates them (see :mod:`mabgrasp.distributed.facade`).

The policy decides on the coordinator's posterior itself and updates it as
rounds come in (:meth:`~mabgrasp.distributed.coordinator.Coordinator.count`
records them at each sync): one posterior, no copy to keep in agreement.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.step import warm_up
from mabgrasp.distributed.actors import acquire_workers
from mabgrasp.distributed.ray_helpers import collect_stats
from mabgrasp.distributed.sample_pool import SamplePool
from mabgrasp.distributed.scheme import PlanContext, SchemeReport
from mabgrasp.distributed.settings import SYNC_PULLS, DistributedConfig
from mabgrasp.planning.stepper import Stepper
from mabgrasp.rng import TAG_PLANNER, TAG_RECOMMEND, generator

__all__ = ["BatchScheme"]


def _plain_recommend(policy: Policy) -> bool:
    return type(policy).recommend is Policy.recommend


class BatchScheme:
    """The batch scheme (:class:`~mabgrasp.distributed.scheme.Scheme`): ``workers``
    sample workers and a :class:`SamplePool`; the loop runs in the driver.

    Parameters
    ----------
    cfg : DistributedConfig
    """

    def __init__(self, cfg: DistributedConfig) -> None:
        self.cfg = cfg
        self.workers: list = []
        self.pool: SamplePool | None = None
        self.ctx: PlanContext | None = None

    def cpus(self) -> int:
        return self.cfg.workers

    def contest_pulls(self) -> int:
        return 0

    def start(self, ctx: PlanContext) -> list:
        """Acquire the workers and send them the source; warm the policy's kernels."""
        cfg = self.cfg
        self.ctx = ctx
        self.workers, version = acquire_workers(ctx.pool, cfg.workers,
                                                ctx.actor_options.get("worker"),
                                                cfg.setup_timeout_s)
        loads = [w.load.remote(ctx.source_ref, version) for w in self.workers]
        self.pool = SamplePool(self.workers, ctx.source_ref, version,
                               max_in_flight_per_worker=cfg.max_in_flight_per_worker,
                               recovery_timeout_s=cfg.recovery_timeout_s)
        warmups = [w.warmup.remote() for w in self.workers]
        warm_up(ctx.policy, min(2, ctx.n_arms))
        return loads + warmups

    def run(self, ctx: PlanContext) -> None:
        self.ctx = ctx
        self.source, self.policy, self.n_arms = ctx.source, ctx.policy, ctx.n_arms
        self.timing = ctx.timing
        self._run_batch()

    def actors(self) -> list:
        return list(self.workers)

    def nodes(self) -> dict[str, list[str]]:
        return {"workers": ray.get([w.node_id.remote() for w in self.workers], timeout=60),
                "subsets": []}

    def report(self, ctx: PlanContext) -> SchemeReport:
        stats = collect_stats([w.stats.remote for w in self.workers],
                              self.cfg.recovery_timeout_s, {"samples": 0, "compute_s": 0.0},
                              ctx.timing.failures)
        pool = self.pool
        return SchemeReport(
            decide_s=0.0, sampling_s=sum(float(s["compute_s"]) for s in stats),
            worker_samples=[int(s["samples"]) for s in stats],
            worker_compute_s=[float(s["compute_s"]) for s in stats],
            extra={"resubmitted_batches": pool.stats.resubmitted,
                   "worker_failures": list(pool.stats.failures)})

    def _run_batch(self) -> None:
        cfg, k_arms = self.cfg, self.n_arms
        m, budget = cfg.arms_per_round, cfg.max_pulls
        policy = self.policy
        policy.prepare(PolicyContext.for_source(self.source, budget, seed=cfg.seed))
        post = self.ctx.coordinator.posterior  # the one posterior: decided on, updated here
        counts = np.zeros(k_arms, dtype=np.int64)
        # Decisions and updates through the planner's stepper; the pulls go to the pool.
        stepper = Stepper(policy, post, counts, generator(cfg.seed, TAG_PLANNER), width=m)
        sync_every = cfg.sync_every or max(1, -(-SYNC_PULLS // m))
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
                arms, j = stepper.choose(budget - assigned)
                inflight.append((r, arms, self.pool.submit_split((r,), arms, j, n_w,
                                                                 cfg.min_batch_s)))
                assigned += int(arms.size)
                self.timing.decide_s += pc() - t0
                self.ctx.on_round(r)
                r += 1
            if not inflight:
                break
            rr, arms, pieces = inflight.popleft()
            rewards = self.pool.gather_split(pieces)
            t0 = pc()
            stepper.learn(arms, rewards)
            # One key per round, recorded by the coordinator at the next sync.
            unsynced.append(((rr,), int(arms.size)))
            done_rounds += 1
            last = not inflight and (stopping or assigned >= budget)
            if done_rounds % sync_every and not last:
                self.timing.decide_s += pc() - t0
                continue
            leaders = None
            if not plain:
                rrng = generator(cfg.seed, TAG_RECOMMEND, rr)
                leaders = np.array([policy.recommend(post, rrng)], dtype=np.int64)
            self.timing.decide_s += pc() - t0
            verdicts.append(self.ctx.count(rr, unsynced, leaders))
            unsynced = []
            # Act on the previous sync's verdict: the rounds in flight when a rule
            # fires are then fixed by the round sequence, not by timing.
            if len(verdicts) >= 2 and self.ctx.verdict(verdicts.popleft()).stop:
                stopping = True
        self.timing.rounds = done_rounds
        while verdicts:
            self.ctx.verdict(verdicts.popleft())
