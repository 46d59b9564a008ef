"""Object-parallel planning: every object of a dataset is one Ray task.

A task plans one object from its file to its answer (shape, GPIS, candidates
and the serial plan; :func:`mabgrasp.dataset.tasks.plan_object`), the fastest path
for one object; the cluster's CPUs plan that many objects at once. The answer
of an object depends on its file and the :class:`~mabgrasp.dataset.tasks.PlanConfig`
only, so it is the same on any node, for any worker count, and after a task was
re-run because its worker or node died.

What is left to plan, the result store and the progress bar are
:func:`mabgrasp.dataset.run.plan_many`'s (which needs no Ray when nothing, or
one object, is left); :func:`run_tasks` runs what it hands over.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterable, Iterator

from mabgrasp.dataset.tasks import ObjectOutcome, ObjectTask, plan_object
from mabgrasp.distributed.ray_helpers import node_id
from mabgrasp.distributed.tasks import DEFAULT_RETRIES, TaskFailure, TaskRunner
from mabgrasp.errors import one_line

__all__ = ["plan_object_task", "run_tasks"]


def plan_object_task(task: ObjectTask) -> ObjectOutcome:
    """The body of an object task: :func:`plan_object` tagged with the Ray node."""
    return plan_object(task, node=node_id())


def _lost(task: ObjectTask, failure: TaskFailure) -> ObjectOutcome:
    return ObjectOutcome(task=task, result=None, error_type=failure.error_type,
                         error=one_line(failure.error or failure.error_type, 300), wall_s=0.0,
                         node="", pid=0)


def run_tasks(tasks: Iterable[ObjectTask], *, address: str | None = None,
              workers: int | None = None, max_retries: int | None = None,
              runner: TaskRunner | None = None) -> Iterator[ObjectOutcome]:
    """Plan ``tasks`` on Ray, one task per object; yield outcomes in completion order.

    The engine of :func:`mabgrasp.dataset.run.plan_many`, which decides what is
    left to plan. While the objects run, a SIGTERM ends the run as an
    interrupted one: Ray's own driver handlers (a native stack dump, exit code
    1 or 15) are replaced by ``SystemExit(143)``, so the local instance is
    stopped, its temp dir removed, and the process exits 128 + SIGTERM as an
    uncaught SIGTERM would; the handler before the run is put back after it.

    Parameters
    ----------
    tasks : iterable of ObjectTask
        Consumed lazily, ``workers`` at a time.
    address, workers, max_retries, runner
        As :func:`mabgrasp.dataset.run.plan_many`.
    """
    own_runner = runner is None
    run = runner or TaskRunner(address, workers=workers,
                               max_retries=DEFAULT_RETRIES if max_retries is None
                               else max_retries)
    previous = _sigterm_handler()
    terminated: list[int] = []

    def on_sigterm(signum, frame) -> None:
        terminated.append(signum)
        raise SystemExit(128 + signum)

    try:
        run.start()
        _set_sigterm(previous if callable(previous) or previous == signal.SIG_IGN
                     else on_sigterm)
        for task, value in run.imap_unordered(plan_object_task, tasks):
            yield _lost(task, value) if isinstance(value, TaskFailure) else value
    except SystemExit:
        # Inside ray.wait/ray.get Ray turns the handler's exception into its own
        # SystemExit(1); the signal decides the exit code.
        if terminated:
            raise SystemExit(128 + terminated[0]) from None
        raise
    finally:
        if own_runner:
            run.close()
        _set_sigterm(previous)


def _sigterm_handler():
    return signal.getsignal(signal.SIGTERM)


def _set_sigterm(handler) -> None:
    """Install ``handler`` for SIGTERM (only the main thread may; None: leave it)."""
    if handler is None or threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGTERM, handler)
