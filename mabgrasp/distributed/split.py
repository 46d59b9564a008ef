"""The split scheme: ``M`` arm-subset actors, each running the policy on its
own arms and sampling them itself, synced once a round, then a contest of
the leaders (see :mod:`mabgrasp.distributed.facade`)."""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import SplitsArms
from mabgrasp.distributed.actors import new_subsets
from mabgrasp.distributed.subset import (
    StaleStateError,
    SubsetConfig,
)
from mabgrasp.distributed.workers import SYSTEM_FAILURES, get_each
from mabgrasp.errors import ClusterError
from mabgrasp.rng import TAG_SPLIT, generator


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
    """The split loop of :class:`~mabgrasp.distributed.facade.DistributedPlan`."""

    def _subset_config(self, s: int) -> SubsetConfig:
        return SubsetConfig(subset_id=s, arms=self.subset_arms[s], seed=self.cfg.seed,
                            context=self._subset_context(s), source=[self._source_ref],
                            source_version=self._version, sub_batch=self._sub_batch)

    def _subset_context(self, s: int) -> PolicyContext:
        """What subset ``s``'s policy is told: its arms' grasp features, its budget."""
        full = PolicyContext.for_source(self.source, self.cfg.max_pulls, seed=self.cfg.seed)
        return full.subset(self.subset_arms[s],
                           max(1, self._main_budget() // len(self.subset_arms)))

    def _start_subsets(self) -> None:
        cfg = self.cfg
        m = cfg.arms_per_round
        self.subset_arms = draw_subsets(self.policy, self.n_arms, m, cfg.seed)
        self._sub_batch = cfg.sub_batch_for(max(a.size for a in self.subset_arms))
        self._policy_ref = ray.put(self.policy)
        if self.warm is not None:
            self.subsets = self.warm.subsets_for(m, self.actor_options.get("subset"))
        else:
            self.subsets = new_subsets(m, self.actor_options.get("subset"))
        self._wait_ready([
            sub.restore.remote(0, self._subset_config(s), self._policy_ref,
                               (np.ones(a.size), np.ones(a.size)), None)
            for s, (sub, a) in enumerate(zip(self.subsets, self.subset_arms, strict=True))
        ], "arm-subset actors")

    def _round_sizes(self, n_total: int) -> list[int]:
        m = len(self.subsets)
        base, extra = divmod(n_total, m)
        return [base + (1 if s < extra else 0) for s in range(m)]

    def _submit_split_round(self, r: int, calls: dict) -> dict:
        """Send round ``r``: ``calls[s](actor)`` submits subset ``s``'s share."""
        refs = {call(self.subsets[s]): s for s, call in calls.items()}
        self._hook(r)
        return refs

    @staticmethod
    def _pull_calls(r: int, sizes: list[int]) -> dict:
        return {s: (lambda sub, n=n: sub.run_round.remote(r, n))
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
            # subset (the driver's calls pace the rounds; see workers.get_each).
            ready, _ = ray.wait(list(waiting), num_returns=len(waiting), timeout=0.2)
            for ref, res in zip(ready, get_each(ready, (StaleStateError, *SYSTEM_FAILURES)),
                                strict=True):
                s = waiting.pop(ref)
                if isinstance(res, BaseException):
                    exc = res  # a lost actor or a stale subset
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

    def _restore_and_run(self, s: int, r: int, call):
        sub = self.subsets[s]
        self.timing.restores += 1
        state = self.coordinator.slice.remote(self.subset_arms[s])
        sub.restore.remote(r, self._subset_config(s), self._policy_ref, state,
                           self._policy_states[s])
        return call(sub)

    def _run_split(self) -> None:
        cfg = self.cfg
        m = len(self.subsets)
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
                self.timing.subset_decide_s += res.decide_s
                self.timing.subset_sample_s += res.sample_s
                self.timing.subset_steps += res.steps
                updates.append(((r, s), res.arms, res.rewards))
            self.timing.decide_s += pc() - t0
            # Act on the previous round's verdict (it had a whole round to
            # arrive): the rounds in flight when a rule fires still run and count,
            # so which rounds run is fixed by the round sequence, not by timing.
            if previous is not None and self._verdict(previous).stop:
                stop = True
            previous = self._sync(r, updates, leaders.copy())
            self.timing.rounds += 1
        r = r_next
        self._verdict(previous)
        self._contest(r, leaders, leader_pulls)

    def _contest(self, r: int, leaders: np.ndarray, leader_pulls: np.ndarray) -> None:
        """The final contest, as one more round: every leader's next
        ``total / m`` pulls, shared among the subsets by pull index
        (:func:`contest_shares`)."""
        total = self._contest_total()
        if total == 0:
            return
        shares = contest_shares(leaders, leader_pulls, total // leaders.size, len(self.subsets),
                                int(getattr(self.source, "shape_block", 1)))
        calls = {s: (lambda sub, a=a, p=p: sub.evaluate.remote(r, a, p))
                 for s, (a, p) in enumerate(shares) if a.size}
        results = self._collect_split_round(r, self._submit_split_round(r, calls), calls)
        updates = []
        for s in sorted(results):
            res = results[s]
            self.timing.subset_sample_s += res.sample_s
            updates.append((("contest", s), res.arms, res.rewards))
        self._verdict(self._sync(r, updates, leaders.copy(), check=False))
        self._leaders = leaders.copy()

    # -- the whole run -------------------------------------------------------
