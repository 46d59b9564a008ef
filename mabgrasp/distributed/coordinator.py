"""The coordinator: the one owner of a distributed plan's global posterior.

:class:`Coordinator` lives in the driver (it was an actor, whose round trip
cost more than its work: see :mod:`~mabgrasp.distributed.facade`). The split
scheme's updates arrive as ``(key, arms, rewards)`` with a unique key per
update (``(round, subset)`` for a split round, ``("contest", subset)`` for its
final contest); a key seen before is ignored, so a retried round can never
count a sample twice, and ``sum(alpha + beta - 2)`` is exactly the number of
samples applied. The batch scheme's policy decides on the coordinator's
posterior itself and updates it as rounds come in, so :meth:`Coordinator.count`
only records them (key ``(round,)``). After each sync it picks the global
best arm (the best posterior mean, over all arms or over the subset leaders),
its credible interval, and checks the stopping rules (budget, Eq. 5 interval
width, separation) on the global posterior. :meth:`Coordinator.progress`
answers while a plan runs.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.stopping import StoppingRule
from mabgrasp.planning.result import Trace
from mabgrasp.rng import TAG_COORD, generator

__all__ = ["Coordinator", "Verdict"]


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
        return self._judge(round_index, leaders, check, applied, t0)

    def count(self, round_index: int, done: Sequence[tuple[Hashable, int]],
              leaders: np.ndarray | None = None, check: bool = True) -> Verdict:
        """Record batches already applied to :attr:`posterior` by its one user
        (the batch scheme), then as :meth:`sync`.

        Parameters
        ----------
        round_index : int
            The last round included.
        done : sequence of (key, n)
            Each batch's key and its number of samples.
        leaders, check
            As for :meth:`sync`.
        """
        t0 = time.perf_counter()
        applied = 0
        for key, n in done:
            self.pulls += int(n)
            self.applied.add(key)
            applied += int(n)
        return self._judge(round_index, leaders, check, applied, t0)

    def _judge(self, round_index: int, leaders, check: bool, applied: int,
               t0: float) -> Verdict:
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
