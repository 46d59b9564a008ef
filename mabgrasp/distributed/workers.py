"""Worker actors, one CPU each: they evaluate batches of pulls (the batch
scheme, brute force) or host arm subsets (the split scheme).

A :class:`SampleWorker` holds one reward source (a
:class:`~mabgrasp.planar.sampler.RewardSampler` with its grasp problem, or synthetic
arms). The source is put in the object store once and loaded into each worker
with one call (tagged with a version number), so every batch carries only
``(arms, pulls)``; workers can be reused by the next plan with a new version.
Rewards are a pure function of ``(seed, arm, pull index)``, so any worker, or a
retry on another node, returns exactly the rewards a serial run would see.

The client side, :class:`~mabgrasp.distributed.sample_pool.SamplePool`, is in
:mod:`mabgrasp.distributed.sample_pool`.

Why a worker starts empty and is sent its source (:meth:`SampleWorker.load`)
rather than constructed with it: measured on 2 workers (fish, K = 1000 grasp
sampler; 2 cores shared, 4 runs, medians), creating them with the source took
6.47 s, creating them empty and loading it 6.61 s, and loading a new source
into warm workers 0.09 s. Construction is no faster for a fresh plan, and a
plan that reuses warm workers would have to create new ones (70x slower), so
the source versions and :class:`StaleSourceError` stay: they are what lets a
restarted or reused worker be told it holds another plan's source.

In the split scheme a worker hosts one or more
:class:`~mabgrasp.distributed.subset.SubsetActor` objects (subset ``s`` on
worker ``s mod W``), so every actor that computes reserves the CPU it uses
(``num_cpus=1``, in its bundle of the placement group :func:`start_workers`
reserves first: :mod:`~mabgrasp.distributed.placement`) and one pool of warm
workers serves both schemes. A subset's rounds depend only on ``(seed,
subset, round)`` and its checkpoint, never on its host, so the answer does
not depend on how many workers host the subsets.
"""

from __future__ import annotations

import copy
import time

import numpy as np
import ray
from ray.util.placement_group import PlacementGroup

from mabgrasp.distributed.placement import (
    DEFAULT_STRATEGY,
    bundle_strategy,
    release,
    reserve,
    worker_bundle,
)
from mabgrasp.distributed.ray_helpers import node_id
from mabgrasp.distributed.subset import StaleStateError, SubsetActor, SubsetRound
from mabgrasp.errors import MabgraspError, check_int

__all__ = ["SampleWorker", "SampleWorkerActor", "StaleSourceError", "start_workers"]

def _writable(a) -> np.ndarray:
    # Read-only arrays (see SampleWorker) would make numba compile again; a
    # copy of a batch's indices costs microseconds.
    return np.array(a, dtype=np.int64, copy=True)


class StaleSourceError(MabgraspError):
    """A worker does not hold the source version a batch was cut for (it was
    restarted, or reused by a new plan); the pool re-sends the source."""


class SampleWorker:
    """Evaluates batches of ``(arm, pull index)`` pairs on one reward source,
    or hosts arm subsets of the split scheme (:meth:`restore_subset`,
    :meth:`run_subset_round`, :meth:`evaluate_subset`).

    Parameters
    ----------
    worker_id : int
        Index in the pool (for reports).
    source : object, optional
        Has ``n_arms`` and ``pull(arms, pulls) -> (n,) uint8``; usually passed
        later with :meth:`load`.
    version : int
        Version number of ``source``.

    Notes
    -----
    The source arrives from the object store, whose numpy arrays are read-only,
    and numba compiles separate (seconds long, on first use) specialisations for
    read-only arrays; the worker therefore keeps a private copy.
    """

    def __init__(self, worker_id: int = 0, source=None, version: int | None = None) -> None:
        self.worker_id = int(worker_id)
        self.source = None
        self.version: int | None = None
        self._subsets: dict[int, SubsetActor] = {}
        self._reset_stats()
        if source is not None:
            self.load(source, version)

    def _reset_stats(self) -> None:
        self.compute_s = 0.0
        self.samples = 0
        self.calls = 0

    def load(self, source, version: int | None) -> int | None:
        """Hold ``source`` (a private copy) as version ``version``; resets the stats."""
        self.source = copy.deepcopy(source)
        self.version = version
        self._reset_stats()
        return version

    def _check(self, version: int | None) -> None:
        if self.source is None or version != self.version:
            raise StaleSourceError(f"worker {self.worker_id} holds source version "
                                   f"{self.version}, batch needs {version}")

    def evaluate(self, arms: np.ndarray, pulls: np.ndarray,
                 version: int | None = None) -> tuple[np.ndarray, float]:
        """Rewards of the pairs ``(arms[i], pulls[i])``.

        Parameters
        ----------
        arms, pulls : (n,) int64
        version : int or None
            Source version the batch was cut for.

        Returns
        -------
        rewards : (n,) uint8
        seconds : float
            Time spent in the sampler.

        Raises
        ------
        StaleSourceError
            This worker holds another source version.
        """
        self._check(version)
        arms, pulls = _writable(arms), _writable(pulls)
        t0 = time.perf_counter()
        rewards = self.source.pull(arms, pulls)
        dt = time.perf_counter() - t0
        self._count(rewards.size, dt)
        return rewards, dt

    def evaluate_grid(self, arms: np.ndarray, pulls: np.ndarray,
                      version: int | None = None) -> tuple[np.ndarray, float]:
        """Rewards of every pair of ``arms`` x ``pulls`` (brute force).

        Parameters
        ----------
        arms : (m,) int64
        pulls : (n,) int64
        version : int or None

        Returns
        -------
        rewards : (m, n) uint8
        seconds : float
        """
        self._check(version)
        arms, pulls = _writable(arms), _writable(pulls)
        t0 = time.perf_counter()
        rewards = self.source.pull(np.repeat(arms, pulls.size), np.tile(pulls, arms.size))
        dt = time.perf_counter() - t0
        self._count(rewards.size, dt)
        return rewards.reshape(arms.size, pulls.size), dt

    def _count(self, n: int, dt: float) -> None:
        self.compute_s += dt
        self.samples += int(n)
        self.calls += 1

    def warmup(self, n: int = 8) -> float:
        """Load the JIT-compiled kernels (and first shape samples); returns seconds."""
        if self.source is None:
            return 0.0
        t0 = time.perf_counter()
        k = int(self.source.n_arms)
        arms = np.arange(min(n, k), dtype=np.int64)
        self.source.pull(arms, np.zeros(arms.size, dtype=np.int64))
        return time.perf_counter() - t0

    def stats(self) -> dict:
        """``{"worker", "samples", "calls", "compute_s", "version", "node"}`` since the
        last :meth:`load` (or restart)."""
        return {"worker": self.worker_id, "samples": self.samples, "calls": self.calls,
                "compute_s": self.compute_s, "version": self.version, "node": self.node_id()}

    def node_id(self) -> str:
        return node_id()

    def ping(self) -> int:
        return self.worker_id

    # The split scheme: this worker hosts arm subsets (see the module docstring).
    def restore_subset(self, subset: int, *args) -> int:
        """:meth:`SubsetActor.restore` of subset ``subset`` (created on first use)."""
        return self._subsets.setdefault(int(subset), SubsetActor()).restore(*args)

    def _subset(self, subset: int) -> SubsetActor:
        sub = self._subsets.get(int(subset))
        if sub is None:
            raise StaleStateError(f"worker {self.worker_id} holds no state of subset {subset} "
                                  f"(it was restarted)")
        return sub

    def run_subset_round(self, subset: int, round_index: int, n_pulls: int) -> SubsetRound:
        """:meth:`SubsetActor.run_round` of subset ``subset``.

        Raises
        ------
        StaleStateError
            This worker does not hold the state the round starts from.
        """
        return self._subset(subset).run_round(round_index, n_pulls)

    def evaluate_subset(self, subset: int, round_index: int, arms: np.ndarray,
                        pulls: np.ndarray) -> SubsetRound:
        """:meth:`SubsetActor.evaluate` of subset ``subset`` (the split contest)."""
        return self._subset(subset).evaluate(round_index, arms, pulls)

    def subset_stats(self, subset: int) -> dict:
        """Samples subset ``subset`` evaluated since its source was loaded (none
        after a restart, as a restarted subset actor would report)."""
        sub = self._subsets.get(int(subset))
        return {"samples": 0} if sub is None else sub.stats()


#: The actor class; created with :func:`start_workers`.
SampleWorkerActor = ray.remote(num_cpus=1)(SampleWorker)


def start_workers(n: int, *, first_id: int = 0, max_restarts: int = -1,
                  options: dict | None = None, timeout_s: float = 120.0,
                  strategy: str = DEFAULT_STRATEGY) -> tuple[list, PlacementGroup]:
    """Reserve a placement group of ``n`` bundles, then start ``n`` empty
    sample-worker actors in it, worker ``i`` in bundle ``i``.

    Load a source with ``ray.get([w.load.remote(ref, version) for w in workers])``
    (or let a :class:`~mabgrasp.distributed.sample_pool.SamplePool` do it).
    The caller owns the group: :func:`~mabgrasp.distributed.placement.release`
    it (which also ends the workers) when they are no longer needed
    (:class:`~mabgrasp.distributed.actors.WarmActors` does).

    Parameters
    ----------
    n : int
        Number of workers.
    first_id : int
        Worker id of the first one.
    max_restarts : int
        Ray restarts a dead worker up to this often (-1: always), in its own
        bundle; the pool then re-sends the source. Calls are not retried by
        Ray (``max_task_retries=0``): the pool re-submits them to a healthy
        worker instead of waiting for the restart.
    options : dict, optional
        Extra ``.options()`` (for example ``resources``); they size each
        bundle (:func:`~mabgrasp.distributed.placement.worker_bundle`) and
        may not choose the placement.
    timeout_s : float
        How long a busy cluster may take to free the group.
    strategy : str
        Placement strategy of the group (default ``PACK``, see
        :mod:`~mabgrasp.distributed.placement`).

    Returns
    -------
    workers : list of ActorHandle
    group : PlacementGroup

    Raises
    ------
    PlacementError
        The cluster cannot hold the group (nothing is started or left reserved).
    """
    n = check_int("workers", n, 1)
    opts = {"max_restarts": int(max_restarts), "max_task_retries": 0}
    opts.update(options or {})
    pg = reserve(n, worker_bundle(options), timeout_s=timeout_s, strategy=strategy,
                 what=f"{n} worker actors")
    try:
        workers = [SampleWorkerActor.options(**opts, scheduling_strategy=bundle_strategy(pg, i))
                   .remote(first_id + i) for i in range(n)]
    except BaseException:
        release(pg)
        raise
    return workers, pg
