"""Many independent units of work as Ray tasks, a bounded window at a time.

:class:`TaskRunner` is the engine behind :func:`mabgrasp.plan_many` (one task
per object) and the experiments' :class:`~mabgrasp.experiments.parallel.StudyPool`
(one task per (object, policies, seed) run).

Why plain tasks (and not Ray Data's streaming ``map``): every unit is already
coarse (tenths of a second to minutes), so Ray's per-call cost (~1 ms) is
small either way; plain tasks give each unit its own retries on a lost worker
or node (``max_retries``), a result per unit as soon as it is done (the store
writes it at once), an exact cap on units running at once, and no extra
executor, block format or object-store traffic between stages. The
measurements are in ``docs/benchmarks.md`` ("Planning datasets").

Window: at most ``workers`` tasks are in flight. The next unit is submitted as
soon as one finishes (before its result is handed on), so the workers stay
busy while neither the object store nor the driver ever holds more than
``workers`` units or results, whatever the number of units.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import ray

from mabgrasp.distributed.session import RaySession, connect
from mabgrasp.errors import ClusterError, check_int

__all__ = ["TaskRunner", "TaskFailure", "DEFAULT_RETRIES"]

#: Re-runs of a unit whose worker or node died (Ray's ``max_retries``).
DEFAULT_RETRIES = 3


@dataclass(frozen=True)
class TaskFailure:
    """A unit whose task could not complete even after its retries.

    Attributes
    ----------
    error_type : str
        The Ray exception's type (``WorkerCrashedError``, ``NodeDiedError``, ...),
        or the unit's own exception type.
    error : str
        Its message.
    exception : BaseException
        The exception ``ray.get`` raised.
    """

    error_type: str
    error: str
    exception: BaseException


class TaskRunner:
    """Run a module-level function over many units as Ray tasks.

    Parameters
    ----------
    address : str, optional
        Ray cluster to join; default: reuse this process's Ray connection, else
        start a local instance on 127.0.0.1 with ``num_cpus`` CPUs (stopped by
        :meth:`close`).
    workers : int, optional
        Tasks at once (default: the cluster's CPUs).
    num_cpus : int, optional
        CPUs of a local instance (default: this machine's).
    max_retries : int
        Re-runs of a task whose worker or node died.
    """

    def __init__(self, address: str | None = None, *, workers: int | None = None,
                 num_cpus: int | None = None, max_retries: int = DEFAULT_RETRIES) -> None:
        self.address = address
        self._want_workers = None if workers is None else check_int("workers", workers, 1)
        self.num_cpus = num_cpus
        self.max_retries = check_int("max_retries", max_retries, 0)
        self._session: RaySession | None = None
        self._remote = None
        self.workers = 0

    def start(self) -> TaskRunner:
        """Connect to Ray (once) and fix the number of workers."""
        if self._session is None:
            self._session = connect(self.address, num_cpus=self.num_cpus)
            cpus = int(ray.cluster_resources().get("CPU", 0))
            if cpus < 1:
                self.close()
                raise ClusterError("the Ray cluster has no CPUs to run tasks on")
            self.workers = self._want_workers or cpus
        return self

    @property
    def startup_s(self) -> float:
        """Seconds ``ray.init`` took (0 for a reused connection or before start)."""
        return 0.0 if self._session is None else self._session.startup_s

    def _apply(self):
        if self._remote is None:
            self._remote = ray.remote(num_cpus=1, max_retries=self.max_retries,
                                      retry_exceptions=False)(_apply)
        return self._remote

    def imap_unordered(self, fn: Callable, units: Iterable) -> Iterator[tuple[object, object]]:
        """``(unit, fn(unit))`` pairs in completion order.

        ``fn`` must be importable by the workers (a module-level function). A
        task that fails even after its retries gives ``(unit, TaskFailure)``
        instead of raising, so one lost unit never ends the others. ``units``
        is consumed lazily, ``workers`` at a time.
        """
        for _, unit, value in self._run(fn, enumerate(units)):
            yield unit, value

    def _run(self, fn: Callable, keyed: Iterable) -> Iterator[tuple[object, object, object]]:
        self.start()
        remote = self._apply()
        it = iter(keyed)
        pending: dict = {}

        def fill() -> None:
            while len(pending) < self.workers:
                try:
                    key, unit = next(it)
                except StopIteration:
                    return
                pending[remote.remote(fn, unit)] = (key, unit)

        fill()
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                ref = ready[0]
                key, unit = pending.pop(ref)
                try:
                    value = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    cause = getattr(exc, "cause", None) or exc
                    value = TaskFailure(type(cause).__name__, str(cause).strip(), exc)
                del ref, ready
                fill()
                yield key, unit, value
        finally:
            # Ctrl-C, an error of the caller or an abandoned iterator: the tasks
            # still running are not waited for.
            for ref in pending:
                ray.cancel(ref, force=False)

    def map(self, fn: Callable, units: Iterable) -> Iterator:
        """``fn(unit)`` for every unit, yielded in the order of ``units``.

        Results that finish early wait in the driver for those before them, so
        at most about ``workers`` are held there in the usual case.

        Raises
        ------
        Exception
            The first failed unit's own exception (Ray re-raises it as an
            instance of its type), in unit order.
        """
        done: dict[int, object] = {}
        nxt = 0
        for i, _, value in self._run(fn, enumerate(units)):
            done[i] = value
            while nxt in done:
                v = done.pop(nxt)
                if isinstance(v, TaskFailure):
                    raise v.exception
                yield v
                nxt += 1

    def close(self) -> None:
        """Stop Ray if this runner started it."""
        if self._session is not None:
            self._session.shutdown()
            self._session = None
        self._remote = None

    def __enter__(self) -> TaskRunner:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


def _apply(fn: Callable, unit):
    """The task body: ``fn(unit)`` on a worker."""
    return fn(unit)
