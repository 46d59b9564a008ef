"""The split scheme: ``M`` arm subsets, each running the policy on its own arms
and sampling them itself on a worker actor, synced once a round, then a
contest of the leaders (see :mod:`mabgrasp.distributed.facade`).

Subset ``s`` is hosted by worker ``s mod W`` (``W = min(M, workers)``, one CPU
each). A subset's rounds depend only on its seed stream and checkpoint, so the
answer is the same for any ``W``.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import ray

from mabgrasp.bandits.policies import SplitsArms
from mabgrasp.distributed.actors import acquire_workers
from mabgrasp.distributed.ray_helpers import SYSTEM_FAILURES, collect_stats, get_each
from mabgrasp.distributed.scheme import PlanContext, SchemeReport
from mabgrasp.distributed.settings import DistributedConfig
from mabgrasp.distributed.subset import StaleStateError, SubsetConfig
from mabgrasp.errors import ClusterError
from mabgrasp.rng import TAG_SPLIT, generator

__all__ = ["SplitScheme", "contest_shares", "draw_subsets"]


def draw_subsets(policy, n_arms: int, m: int, seed: int) -> list[np.ndarray]:
    """The split scheme's ``m`` disjoint arm subsets, each sorted ``(n_s,) int64``.

    A prepared policy may draw its own (a
    :class:`~mabgrasp.bandits.policies.SplitsArms`: the correlated ones keep
    kernel neighbours together); otherwise they are uniformly random. Both
    draw from the ``(seed, TAG_SPLIT)`` stream.
    """
    rng = generator(seed, TAG_SPLIT)
    if isinstance(policy, SplitsArms):
        parts = policy.split_arms(m, rng)
    else:
        parts = np.array_split(rng.permutation(n_arms), m)
    return [np.sort(a).astype(np.int64) for a in parts]


def contest_shares(leaders: np.ndarray, starts: np.ndarray, n: int, m: int,
                   block: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    """The final contest's pulls, shared among ``m`` subsets by pull index.

    Leader ``l`` is pulled at indices ``starts[l] .. starts[l] + n - 1`` (its
    next ``n`` pulls, as if its own subset pulled it). Rewards are pure
    functions of (seed, arm, pull), so who evaluates a pair changes no answer;
    under common random numbers one shape grid serves every leader's pull of
    that index, so each subset takes a contiguous share of the distinct pull
    indices, cut at multiples of ``block`` (the sampler's
    :attr:`~mabgrasp.planar.sampler.RewardSampler.shape_block`): every grid is then
    sampled by one subset, instead of each subset sampling its leader's
    ``n`` grids, most of which the other leaders also need.

    Parameters
    ----------
    leaders : (L,) int
        Global arm ids.
    starts : (L,) int
        Each leader's pulls so far.
    n : int
        Contest pulls per leader.
    m : int
        Subsets.
    block : int
        Grid block size (1: cut anywhere).

    Returns
    -------
    list of m ((n_s,) int64 arms, (n_s,) int64 pulls)
        Together, exactly the ``L * n`` pairs, each once.
    """
    leaders = np.asarray(leaders, dtype=np.int64)
    starts = np.asarray(starts, dtype=np.int64)
    arms = np.repeat(leaders, n)
    pulls = (starts[:, None] + np.arange(n, dtype=np.int64)[None, :]).ravel()
    blocks = np.unique(pulls // block)
    # Contiguous runs of blocks of near-equal length, one per subset.
    cuts = [chunk[0] for chunk in np.array_split(blocks, m)[1:] if chunk.size]
    owner = np.searchsorted(np.asarray(cuts, dtype=np.int64), pulls // block, side="right")
    return [(arms[owner == s], pulls[owner == s]) for s in range(m)]


class SplitScheme:
    """The split scheme (:class:`~mabgrasp.distributed.scheme.Scheme`): ``M``
    arm subsets on ``min(M, workers)`` worker actors, synced once a round, and
    a final contest of their leaders.

    Parameters
    ----------
    cfg : DistributedConfig
    """

    def __init__(self, cfg: DistributedConfig) -> None:
        self.cfg = cfg
        self.hosts: list = []
        self.subset_arms: list = []
        self.ctx: PlanContext | None = None
        self._version = 0
        self._sub_batch = 0
        self._policy_ref = None
        self._policy_states: list = []
        self._leaders: np.ndarray | None = None
        self.restores = 0
        self.decide_s = self.sample_s = 0.0
        self.steps = 0

    def cpus(self) -> int:
        return min(self.cfg.arms_per_round, self.cfg.workers)

    def contest_pulls(self) -> int:
        cfg = self.cfg
        m = cfg.arms_per_round
        if m == 1 or cfg.contest_fraction == 0:
            return 0
        per = max(1, int(round(cfg.contest_fraction * cfg.max_pulls / m)))
        total = per * m
        # The main phase must still give every subset a pull.
        return total if cfg.max_pulls - total >= m else 0

    def _main_budget(self) -> int:
        return self.cfg.max_pulls - self.contest_pulls()

    def _host(self, s: int):
        return self.hosts[s % len(self.hosts)]

    def _subset_config(self, s: int) -> SubsetConfig:
        return SubsetConfig(subset_id=s, arms=self.subset_arms[s], seed=self.cfg.seed,
                            context=self._subset_context(s), source=[self.ctx.source_ref],
                            source_version=self._version, sub_batch=self._sub_batch)

    def _subset_context(self, s: int):
        """What subset ``s``'s policy is told: its arms' grasp features, its budget."""
        return self.ctx.policy_context().subset(
            self.subset_arms[s], max(1, self._main_budget() // len(self.subset_arms)))

    def start(self, ctx: PlanContext) -> list:
        """Draw the subsets, acquire their hosts and restore every subset's start."""
        cfg = self.cfg
        self.ctx = ctx
        m = cfg.arms_per_round
        self.subset_arms = draw_subsets(ctx.policy, ctx.n_arms, m, cfg.seed)
        self._sub_batch = cfg.sub_batch_for(max(a.size for a in self.subset_arms))
        self._policy_ref = ray.put(ctx.policy)
        self.hosts, self._version = acquire_workers(ctx.pool, self.cpus(),
                                                    ctx.actor_options.get("subset"),
                                                    cfg.setup_timeout_s)
        return [self._host(s).restore_subset.remote(s, 0, self._subset_config(s),
                                                    self._policy_ref,
                                                    (np.ones(a.size), np.ones(a.size)), None)
                for s, a in enumerate(self.subset_arms)]

    def actors(self) -> list:
        return list(self.hosts)

    def nodes(self) -> dict[str, list[str]]:
        ids = ray.get([h.node_id.remote() for h in self.hosts], timeout=60)
        return {"workers": [], "subsets": [ids[s % len(ids)] for s in range(len(self.subset_arms))]}

    def report(self, ctx: PlanContext) -> SchemeReport:
        calls = [lambda s=s: self._host(s).subset_stats.remote(s)
                 for s in range(len(self.subset_arms))]
        stats = collect_stats(calls, self.cfg.recovery_timeout_s, {"samples": 0},
                              ctx.timing.failures)
        return SchemeReport(
            decide_s=self.decide_s, sampling_s=self.sample_s, worker_samples=[],
            worker_compute_s=[],
            extra={"subsets": len(self.subset_arms), "subset_hosts": len(self.hosts),
                   "subset_sizes": [a.size for a in self.subset_arms],
                   "contest_pulls": self.contest_pulls(),
                   "leaders": None if self._leaders is None else self._leaders.tolist(),
                   "subset_decide_s": self.decide_s, "subset_steps": self.steps,
                   "subset_sample_s": self.sample_s,
                   "subset_samples": [int(s["samples"]) for s in stats],
                   "subset_restores": self.restores, "sub_batch": self._sub_batch})

    def _round_sizes(self, n_total: int) -> list[int]:
        m = len(self.subset_arms)
        base, extra = divmod(n_total, m)
        return [base + (1 if s < extra else 0) for s in range(m)]

    def _submit_split_round(self, r: int, calls: dict) -> dict:
        """Send round ``r``: ``calls[s](host)`` submits subset ``s``'s share."""
        refs = {call(self._host(s)): s for s, call in calls.items()}
        self.ctx.on_round(r)
        return refs

    @staticmethod
    def _pull_calls(r: int, sizes: list[int]) -> dict:
        return {s: (lambda host, s=s, n=n: host.run_subset_round.remote(s, r, n))
                for s, n in enumerate(sizes) if n > 0}

    def _collect_split_round(self, r: int, refs: dict, calls: dict) -> dict:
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
                    waiting[self._restore_and_run(s, r, calls[s])] = s
            if not waiting:
                time.sleep(0.05)
                continue
            # All at once: a wait and a get for the round, not one of each per
            # subset (the driver's calls pace the rounds; see ray_helpers.get_each).
            ready, _ = ray.wait(list(waiting), num_returns=len(waiting), timeout=0.2)
            for ref, res in zip(ready, get_each(ready, (StaleStateError, *SYSTEM_FAILURES)),
                                strict=True):
                s = waiting.pop(ref)
                if isinstance(res, BaseException):
                    exc = res  # a lost host or a stale subset
                    t_fail = first_failure.setdefault(s, time.monotonic())
                    if time.monotonic() - t_fail > cfg.recovery_timeout_s:
                        raise ClusterError(f"arm-subset actor {s} did not recover within "
                                           f"{cfg.recovery_timeout_s:.0f} s "
                                           f"({type(exc).__name__})") from None
                    if not isinstance(exc, StaleStateError):
                        self.ctx.timing.failures.append(f"subset {s}: {type(exc).__name__}")
                    retry_at[s] = time.monotonic() + (
                        0.0 if isinstance(exc, StaleStateError) else 0.2)
                    continue
                results[s] = res
        return results

    def _restore_and_run(self, s: int, r: int, call):
        host = self._host(s)
        self.restores += 1
        state = self.ctx.coordinator.slice(self.subset_arms[s])
        host.restore_subset.remote(s, r, self._subset_config(s), self._policy_ref, state,
                                   self._policy_states[s])
        return call(host)

    def run(self, ctx: PlanContext) -> None:
        self.ctx = ctx
        cfg = self.cfg
        m = len(self.subset_arms)
        main_budget = self._main_budget()
        per_round = cfg.round_pulls or max(2 * m * self._sub_batch, m * cfg.min_round_pulls,
                                           main_budget // 25)
        per_round = max(m, min(per_round, main_budget))
        self._policy_states = [None] * m
        leaders = np.zeros(m, dtype=np.int64)
        leader_pulls = np.zeros(m, dtype=np.int64)
        # Up to ``rounds_in_flight`` rounds are queued at each subset, so it
        # starts the next round as soon as it finishes one, while the driver
        # packs and syncs. A round's size is fixed when it is submitted.
        depth = cfg.rounds_in_flight
        inflight: deque = deque()
        assigned = r_next = 0
        stop = False
        previous = None
        pc = time.perf_counter
        while True:
            while not stop and len(inflight) < depth and assigned < main_budget:
                sizes = self._round_sizes(min(per_round, main_budget - assigned))
                calls = self._pull_calls(r_next, sizes)
                inflight.append((r_next, self._submit_split_round(r_next, calls), calls))
                assigned += sum(sizes)
                r_next += 1
            if not inflight:
                break
            r, refs, calls = inflight.popleft()
            results = self._collect_split_round(r, refs, calls)
            t0 = pc()
            updates = []
            for s in sorted(results):
                res = results[s]
                leaders[s] = res.leader
                leader_pulls[s] = res.leader_pulls
                self._policy_states[s] = res.policy_state
                self.decide_s += res.decide_s
                self.sample_s += res.sample_s
                self.steps += res.steps
                updates.append(((r, s), res.arms, res.rewards))
            ctx.timing.decide_s += pc() - t0
            # Act on the previous round's verdict: the rounds in flight when a
            # rule fires still run and count, so which rounds run is fixed by
            # the round sequence, not by timing.
            if previous is not None and ctx.verdict(previous).stop:
                stop = True
            previous = ctx.sync(r, updates, leaders.copy())
            ctx.timing.rounds += 1
        r = r_next
        ctx.verdict(previous)
        self._contest(r, leaders, leader_pulls)

    def _contest(self, r: int, leaders: np.ndarray, leader_pulls: np.ndarray) -> None:
        """The final contest, as one more round: every leader's next
        ``total / m`` pulls, shared among the subsets by pull index
        (:func:`contest_shares`)."""
        total = self.contest_pulls()
        if total == 0:
            return
        block = int(getattr(self.ctx.source, "shape_block", 1))
        shares = contest_shares(leaders, leader_pulls, total // leaders.size,
                                len(self.subset_arms), block)
        calls = {s: (lambda host, s=s, a=a, p=p: host.evaluate_subset.remote(s, r, a, p))
                 for s, (a, p) in enumerate(shares) if a.size}
        results = self._collect_split_round(r, self._submit_split_round(r, calls), calls)
        updates = []
        for s in sorted(results):
            res = results[s]
            self.sample_s += res.sample_s
            updates.append((("contest", s), res.arms, res.rewards))
        self.ctx.verdict(self.ctx.sync(r, updates, leaders.copy(), check=False))
        self._leaders = leaders.copy()
