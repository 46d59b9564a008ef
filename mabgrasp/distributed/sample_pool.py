"""The pool that streams batches of pulls to the sample workers.

:class:`SamplePool` is the client side of :mod:`mabgrasp.distributed.workers`,
used by the batch scheme and brute force: it keeps at most
``max_in_flight_per_worker`` batches queued per worker, collects results with
``ray.wait`` as they finish, and when a worker (or its node) dies it re-submits
the lost batch, with the same ``(arm, pull)`` indices, to a healthy worker. A
restarted worker has lost its source; the pool re-sends it. Callers receive
each batch's rewards exactly once.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field

import numpy as np
import ray

from mabgrasp.distributed.ray_helpers import SYSTEM_FAILURES, compact_indices
from mabgrasp.distributed.workers import StaleSourceError
from mabgrasp.errors import ClusterError, ConfigError, check_int

__all__ = ["SamplePool", "PoolStats"]

#: Per-sample cost assumed before a pool has measured one (the CRN grasp sampler).
_DEFAULT_SAMPLE_S = 2e-6
#: Source re-sends for one batch before the pool gives up.
_MAX_RELOADS = 5


@dataclass
class _Batch:
    key: Hashable
    arms: np.ndarray
    pulls: np.ndarray
    grid: bool
    reloads: int = 0


@dataclass
class PoolStats:
    """What a :class:`SamplePool` did.

    Attributes
    ----------
    batches : int
        Batches whose rewards were delivered (each once).
    samples : int
        Rewards delivered.
    resubmitted : int
        Batches sent again after their worker failed.
    reloads : int
        Times the source was re-sent to a worker that had lost it.
    compute_s : float
        Sampler time reported by the workers for delivered batches.
    failures : list of str
        One line per worker failure seen.
    """

    batches: int = 0
    samples: int = 0
    resubmitted: int = 0
    reloads: int = 0
    compute_s: float = 0.0
    failures: list = field(default_factory=list)


class SamplePool:
    """Streams batches to worker actors, a bounded number in flight per worker.

    Parameters
    ----------
    workers : sequence of ActorHandle
        Sample workers (see :func:`start_workers`).
    source : ObjectRef
        The reward source in the object store (re-sent to restarted workers).
    version : int
        Its version number; batches are cut for this version.
    load : bool
        Send the source to every worker now (the caller may have done it).
    preferred : sequence of int, optional
        Indices of the workers to use while any of them is healthy (an arm-subset
        actor's share); the others take over only when all of these have failed.
    max_in_flight_per_worker : int
        Batches queued at one worker: 2 keeps a worker busy while the next
        batch travels, and bounds what is lost when it dies.
    recovery_timeout_s : float
        How long to wait for any worker to come back when all have failed
        before raising :class:`~mabgrasp.errors.ClusterError`.
    """

    def __init__(self, workers: Sequence, source: ray.ObjectRef, version: int = 0, *,
                 load: bool = False, preferred: Sequence[int] | None = None,
                 max_in_flight_per_worker: int = 2, recovery_timeout_s: float = 120.0) -> None:
        if not workers:
            raise ConfigError("a sample pool needs at least one worker")
        max_in_flight_per_worker = check_int("max_in_flight_per_worker",
                                             max_in_flight_per_worker, 1)
        self.workers = list(workers)
        n = len(self.workers)
        pref = list(range(n)) if preferred is None else [int(w) for w in preferred]
        if not pref or any(not 0 <= w < n for w in pref):
            raise ConfigError(f"preferred workers must be indices in [0, {n})")
        self._preferred = pref
        self._others = [w for w in range(n) if w not in pref]
        self._cap = int(max_in_flight_per_worker)
        self._recovery_timeout_s = float(recovery_timeout_s)
        self._healthy = [True] * n
        self._load = [0] * n
        self._turn = 0
        self._queue: deque[_Batch] = deque()
        self._inflight: dict = {}
        self._pings: dict = {}
        self._next_ping = [0.0] * n
        self._done: dict = {}
        self._pending: set = set()
        self._compute: dict = {}
        self.stats = PoolStats()
        self.source = source
        self.version = int(version)
        if load:
            ray.get([w.load.remote(source, self.version) for w in self.workers])

    # -- submission ---------------------------------------------------------
    def submit(self, key: Hashable, arms: np.ndarray, pulls: np.ndarray, *,
               grid: bool = False) -> None:
        """Queue one batch; its rewards are collected with :meth:`gather`.

        Parameters
        ----------
        key : hashable
            Unique among batches not yet gathered, e.g. ``(round, batch)``.
        arms, pulls : (n,) int64
            The pairs to evaluate (with ``grid``: ``(m,)`` arms and ``(n,)``
            pull indices, every combination).
        grid : bool
            Evaluate the product ``arms x pulls`` (brute force).
        """
        if key in self._pending:
            raise ConfigError(f"batch key {key!r} is already pending")
        self._pending.add(key)
        self._queue.append(_Batch(key, compact_indices(arms), compact_indices(pulls),
                                  bool(grid)))
        self._pump()

    def _pick(self) -> int | None:
        for group in (self._preferred, self._others):
            live = [w for w in group if self._healthy[w]]
            if not live:
                continue
            free = [w for w in live if self._load[w] < self._cap]
            if not free:
                # A healthy preferred worker is only busy: wait for it rather
                # than spilling onto another subset's share.
                return None
            low = min(self._load[w] for w in free)
            ties = [w for w in free if self._load[w] == low]
            self._turn += 1
            return ties[self._turn % len(ties)]
        return None

    def _pump(self) -> None:
        while self._queue:
            w = self._pick()
            if w is None:
                return
            b = self._queue.popleft()
            actor = self.workers[w]
            ref = (actor.evaluate_grid if b.grid else actor.evaluate).remote(
                b.arms, b.pulls, self.version)
            self._inflight[ref] = (b, w)
            self._load[w] += 1

    # -- failures -----------------------------------------------------------
    def _fail(self, w: int, exc: BaseException) -> None:
        if self._healthy[w]:
            self.stats.failures.append(f"worker {w}: {type(exc).__name__}")
        self._healthy[w] = False
        self._next_ping[w] = time.monotonic()

    def _send_pings(self) -> None:
        now = time.monotonic()
        pinging = set(self._pings.values())
        for w, ok in enumerate(self._healthy):
            if not ok and w not in pinging and now >= self._next_ping[w]:
                self._pings[self.workers[w].ping.remote()] = w

    # -- collection ---------------------------------------------------------
    def _step(self, timeout: float) -> None:
        self._send_pings()
        self._pump()
        refs = list(self._inflight) + list(self._pings)
        if not refs:
            time.sleep(min(timeout, 0.05))
            return
        ready, _ = ray.wait(refs, num_returns=1, timeout=timeout)
        for ref in ready:
            if ref in self._pings:
                w = self._pings.pop(ref)
                try:
                    ray.get(ref)
                except SYSTEM_FAILURES:
                    # Still restarting (or gone): ask again a little later.
                    self._next_ping[w] = time.monotonic() + 0.2
                else:
                    self._healthy[w] = True
                continue
            b, w = self._inflight.pop(ref)
            self._load[w] -= 1
            try:
                rewards, dt = ray.get(ref)
            except StaleSourceError as exc:
                b.reloads += 1
                if b.reloads > _MAX_RELOADS:
                    raise ClusterError(f"worker {w} keeps losing its source: {exc}") from None
                # A restarted (or reused) worker: send the source, then the
                # batch again; calls to one actor run in order.
                self.workers[w].load.remote(self.source, self.version)
                self.stats.reloads += 1
                self._queue.appendleft(b)
                continue
            except SYSTEM_FAILURES as exc:
                self._fail(w, exc)
                self.stats.resubmitted += 1
                self._queue.appendleft(b)
                continue
            self._done[b.key] = rewards
            self._compute[b.key] = float(dt)
        self._pump()

    def gather(self, keys: Sequence[Hashable]) -> list[np.ndarray]:
        """Block until the batches ``keys`` are evaluated; their rewards, in order.

        Each batch is delivered once and then forgotten by the pool.

        Raises
        ------
        ClusterError
            No worker was reachable for ``recovery_timeout_s``.
        """
        keys = list(keys)
        last_progress = time.monotonic()
        while True:
            missing = [k for k in keys if k not in self._done]
            if not missing:
                break
            n_before = len(self._done)
            self._step(0.25)
            if len(self._done) > n_before or any(self._healthy):
                last_progress = time.monotonic()
            elif time.monotonic() - last_progress > self._recovery_timeout_s:
                raise ClusterError(
                    f"no sample worker reachable for {self._recovery_timeout_s:.0f} s "
                    f"({len(self.stats.failures)} failures)")
        out = []
        for k in keys:
            r = self._done.pop(k)
            self._pending.discard(k)
            self.stats.batches += 1
            self.stats.samples += int(r.size)
            self.stats.compute_s += self._compute.pop(k)
            out.append(r)
        return out

    def submit_split(self, key: tuple, arms: np.ndarray, pulls: np.ndarray, max_parts: int,
                     min_batch_s: float) -> list[tuple[Hashable, int, int]]:
        """Cut one decision's pulls into batches and queue them.

        As many batches as ``max_parts`` while each still runs for
        ``min_batch_s`` (see :meth:`parts_for`), contiguous and never empty.

        Parameters
        ----------
        key : tuple
            Prefix of the batch keys; batch ``b`` is keyed ``(*key, b)``.
        arms, pulls : (n,) int64
        max_parts : int
            Usually the number of workers sharing the decision.
        min_batch_s : float

        Returns
        -------
        list of (batch key, lo, hi)
            Batch ``b`` holds pairs ``lo:hi``; pass the list to :meth:`gather_split`.
        """
        n = int(np.asarray(arms).size)
        parts = self.parts_for(n, max_parts, min_batch_s)
        bounds = np.linspace(0, n, parts + 1).astype(np.int64)
        pieces = []
        for b, (lo, hi) in enumerate(zip(bounds[:-1].tolist(), bounds[1:].tolist(),
                                         strict=True)):
            if hi > lo:
                self.submit((*key, b), arms[lo:hi], pulls[lo:hi])
                pieces.append(((*key, b), lo, hi))
        return pieces

    def gather_split(self, pieces: Sequence[tuple[Hashable, int, int]]) -> np.ndarray:
        """Rewards of a decision queued with :meth:`submit_split`, in its order.

        Returns
        -------
        (n,) uint8
        """
        if not pieces:
            return np.zeros(0, dtype=np.uint8)
        parts = self.gather([key for key, _, _ in pieces])
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def map(self, batches: Sequence[tuple[Hashable, np.ndarray, np.ndarray]], *,
            grid: bool = False) -> list[np.ndarray]:
        """Submit ``(key, arms, pulls)`` batches and gather them, in order."""
        for key, arms, pulls in batches:
            self.submit(key, arms, pulls, grid=grid)
        return self.gather([b[0] for b in batches])

    def parts_for(self, n: int, max_parts: int, min_batch_s: float) -> int:
        """How many batches to cut ``n`` pulls into: as many as ``max_parts``
        while each still runs for ``min_batch_s`` at the per-sample cost
        measured so far (about 2 us before any measurement)."""
        per = (self.stats.compute_s / self.stats.samples if self.stats.samples
               else _DEFAULT_SAMPLE_S)
        return int(max(1, min(max_parts, int(n * per / min_batch_s))))
