"""The interface between the distributed facade and its two schemes.

A scheme (:class:`Scheme`: :class:`~mabgrasp.distributed.batch.BatchScheme`,
:class:`~mabgrasp.distributed.split.SplitScheme`) is an object that owns its
actors and its loop; the facade (:mod:`~mabgrasp.distributed.facade`) owns the
plan around it and hands each scheme one :class:`PlanContext`: the source and
policy, the settings, the coordinator (the one owner of the global posterior),
the round hook and the counters. Neither side reaches into the other.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.distributed.coordinator import Coordinator, Verdict
from mabgrasp.distributed.ray_helpers import wait_ready
from mabgrasp.distributed.settings import DistributedConfig
from mabgrasp.errors import ConfigError

__all__ = ["PlanContext", "Scheme", "SchemeReport", "Timing"]


@dataclass
class Timing:
    """Driver-side counters of one plan (mutable; filled while it runs).

    Attributes
    ----------
    decide_s : float
        Driver seconds deciding and applying rewards.
    coord_s : float
        Driver seconds in the coordinator's syncs.
    syncs, rounds : int
    failures : list of str
        One line per actor failure seen.
    """

    decide_s: float = 0.0
    coord_s: float = 0.0
    syncs: int = 0
    rounds: int = 0
    failures: list = field(default_factory=list)


@dataclass(frozen=True)
class SchemeReport:
    """What a scheme adds to the plan's result.

    Attributes
    ----------
    decide_s : float
        Seconds deciding outside the driver (the subsets').
    sampling_s : float
        Seconds sampling, summed over the actors.
    worker_samples : list of int
        Samples of each sample worker (empty when none sampled).
    worker_compute_s : list of float
    extra : dict
        Scheme-specific fields of ``PlanResult.extra``.
    """

    decide_s: float
    sampling_s: float
    worker_samples: list
    worker_compute_s: list
    extra: dict

    def __post_init__(self) -> None:
        if len(self.worker_samples) != len(self.worker_compute_s):
            raise ConfigError("a scheme report needs one compute time per worker")


@dataclass(frozen=True)
class PlanContext:
    """What a scheme may use of the plan it runs in.

    Attributes
    ----------
    source : reward source
    source_ref : ObjectRef
        ``source`` in the object store (put once per plan).
    policy : Policy
        Prepared for the whole problem.
    cfg : DistributedConfig
    coordinator : Coordinator
        The global posterior, best arm, stopping rules and trace.
    pool : WarmActors
        Where the scheme gets its workers: the caller's warm actors, or the
        plan's own (closed with their placement groups when the plan ends).
    actor_options : dict
        Extra Ray options by role (``"worker"``, ``"subset"``).
    on_round : callable
        ``on_round(round)`` after each round is submitted.
    on_verdict : callable
        ``on_verdict(verdict)`` for each verdict acted on (the progress bar).
    timing : Timing
    """

    source: Any
    source_ref: ray.ObjectRef
    policy: Policy
    cfg: DistributedConfig
    coordinator: Coordinator
    pool: Any
    actor_options: dict
    on_round: Callable[[int], None]
    on_verdict: Callable[[Verdict], None]
    timing: Timing

    def __post_init__(self) -> None:
        if not isinstance(self.cfg, DistributedConfig):
            raise ConfigError("a plan context needs a DistributedConfig")

    @property
    def n_arms(self) -> int:
        return int(self.source.n_arms)

    def policy_context(self) -> PolicyContext:
        """The whole problem as a policy sees it (budget: the plan's)."""
        return PolicyContext.for_source(self.source, self.cfg.max_pulls, seed=self.cfg.seed)

    def sync(self, round_index: int, updates: Sequence[tuple[Hashable, np.ndarray, np.ndarray]],
             leaders: np.ndarray | None, check: bool = True) -> Verdict:
        """:meth:`Coordinator.sync`, timed."""
        return self._timed(self.coordinator.sync, round_index, updates, leaders, check)

    def count(self, round_index: int, done: Sequence[tuple[Hashable, int]],
              leaders: np.ndarray | None) -> Verdict:
        """:meth:`Coordinator.count`, timed."""
        return self._timed(self.coordinator.count, round_index, done, leaders)

    def _timed(self, fn, *args) -> Verdict:
        t0 = time.perf_counter()
        v = fn(*args)
        self.timing.coord_s += time.perf_counter() - t0
        self.timing.syncs += 1
        return v

    def verdict(self, v: Verdict) -> Verdict:
        """Act on ``v``: report it (progress) and hand it back."""
        self.on_verdict(v)
        return v

    def wait_ready(self, refs: list, what: str) -> list:
        """:func:`~mabgrasp.distributed.ray_helpers.wait_ready` within ``setup_timeout_s``."""
        return wait_ready(refs, self.cfg.setup_timeout_s, what,
                          f"; are {self.cfg.workers} CPUs free?")


class Scheme(Protocol):
    """A distributed scheme: its actors, its loop, its part of the result.

    The facade calls, in order, :meth:`start`, :meth:`run`, :meth:`nodes` (any
    time after start), :meth:`report`, and :meth:`actors` to kill them.
    """

    def cpus(self) -> int:
        """CPUs the scheme's actors reserve (one each)."""
        ...

    def contest_pulls(self) -> int:
        """Pulls reserved from the budget after the main phase (its stopping
        rules see ``max_pulls - contest_pulls()``)."""
        ...

    def start(self, ctx: PlanContext) -> list:
        """Acquire and configure the actors; refs to wait for before :meth:`run`."""
        ...

    def run(self, ctx: PlanContext) -> None:
        """The plan's loop, to its last verdict."""
        ...

    def actors(self) -> list:
        """Handles of the actors this plan used."""
        ...

    def nodes(self) -> dict[str, list[str]]:
        """Node ids of the actors by role (``"workers"``, ``"subsets"``)."""
        ...

    def report(self, ctx: PlanContext) -> SchemeReport:
        """Counters after :meth:`run`."""
        ...
