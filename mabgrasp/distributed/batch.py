"""The batch scheme: one policy in the driver draws ``M`` arms a round; the
sample pool evaluates them (see :mod:`mabgrasp.distributed.facade`)."""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.distributed.settings import SYNC_PULLS
from mabgrasp.distributed.workers import (
    compact_indices,
)
from mabgrasp.planning.stepper import Stepper
from mabgrasp.rng import TAG_PLANNER, TAG_RECOMMEND, generator


def _plain_recommend(policy: Policy) -> bool:
    return type(policy).recommend is Policy.recommend


class BatchScheme:
    """The batch loop of :class:`~mabgrasp.distributed.facade.DistributedPlan`."""

    def _run_batch(self) -> None:
        cfg, k_arms = self.cfg, self.n_arms
        m, budget = cfg.arms_per_round, cfg.max_pulls
        policy = self.policy
        policy.prepare(PolicyContext.for_source(self.source, budget, seed=cfg.seed))
        post = BetaPosterior(k_arms)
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
                self._hook(r)
                r += 1
            if not inflight:
                break
            rr, arms, pieces = inflight.popleft()
            rewards = self.pool.gather_split(pieces)
            t0 = pc()
            stepper.learn(arms, rewards)
            # One update per round: the coordinator applies each key once.
            unsynced.append(((rr,), compact_indices(arms), rewards))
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
            verdicts.append(self._sync(rr, unsynced, leaders))
            unsynced = []
            # Act on the previous sync's verdict: the rounds in flight when a rule
            # fires are then fixed by the round sequence, not by timing.
            if len(verdicts) >= 2 and self._verdict(verdicts.popleft()).stop:
                stopping = True
        self.timing.rounds = done_rounds
        while verdicts:
            self._verdict(verdicts.popleft())

    # -- split scheme --------------------------------------------------------
