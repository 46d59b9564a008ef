"""The Ray helpers every part of the distributed package shares.

Failure classification (:data:`SYSTEM_FAILURES`, :func:`get_each`), waiting for
actors with a timeout (:func:`wait_ready`), asking actors for their counters
after a plan (:func:`collect_stats`), killing actors (:func:`kill_actors`),
the node this process runs on (:func:`node_id`) and the compact wire form of
index arrays (:func:`compact_indices`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np
import ray

from mabgrasp.errors import ClusterError

__all__ = ["SYSTEM_FAILURES", "collect_stats", "compact_indices",
           "get_each", "kill_actors", "node_id", "wait_ready"]

#: Errors that mean "the actor or its node went away", as opposed to an error
#: raised by the actor's own code (a ``RayTaskError``), which is re-raised.
SYSTEM_FAILURES: tuple[type[BaseException], ...] = (
    ray.exceptions.RayActorError,
    ray.exceptions.ObjectLostError,
    ray.exceptions.WorkerCrashedError,
    ray.exceptions.NodeDiedError,
    ray.exceptions.LocalRayletDiedError,
)


def get_each(refs: list, failures: tuple[type[BaseException], ...] = SYSTEM_FAILURES) -> list:
    """``ray.get`` of each ref, a failure (one of ``failures``: a lost actor, a
    stale subset) in place of its value: one call when none failed (~0.25 ms
    of driver CPU a call), one per ref otherwise. Other errors propagate."""
    try:
        return ray.get(refs)
    except failures:
        pass
    out = []
    for ref in refs:
        try:
            out.append(ray.get(ref))
        except failures as exc:
            out.append(exc)
    return out


def wait_ready(refs: list, timeout_s: float, what: str, hint: str = "") -> list:
    """The values of ``refs`` (actor start-up calls), within ``timeout_s``.

    Raises
    ------
    ClusterError
        Some are not ready in time (``hint`` says why that may be), or an
        actor was lost.
    """
    if not refs:
        return []
    _, pending = ray.wait(refs, num_returns=len(refs), timeout=timeout_s)
    if pending:
        raise ClusterError(f"timed out after {timeout_s:.0f} s waiting for {what} "
                           f"({len(pending)} of {len(refs)} not ready{hint})")
    try:
        return ray.get(refs)
    except SYSTEM_FAILURES as exc:
        raise ClusterError(f"{what} failed: {type(exc).__name__}") from None


def collect_stats(calls: Sequence[Callable[[], ray.ObjectRef]], timeout_s: float,
                  empty: dict, failures: list) -> list[dict]:
    """Each actor's counters after a plan, ``calls[i]()`` submitting actor ``i``'s.

    The answer is already in: an actor whose node is being replaced (a restart
    after the last round, or a live node the health check gave up on under
    load) is asked again until ``timeout_s``, then reported as ``empty``
    (a line appended to ``failures``) rather than failing the finished plan.
    """
    out: list = [None] * len(calls)
    deadline = time.monotonic() + timeout_s
    while True:
        todo = [i for i, v in enumerate(out) if v is None]
        if not todo:
            return out
        for i, v in zip(todo, get_each([calls[i]() for i in todo]), strict=True):
            if not isinstance(v, BaseException):
                out[i] = v
            elif time.monotonic() > deadline:
                out[i] = dict(empty)
                failures.append(f"stats of actor {i}: {type(v).__name__}")
        if any(v is None for v in out):
            time.sleep(0.2)


def kill_actors(actors: Iterable) -> None:
    """Kill each actor (None entries and actors already gone are skipped)."""
    for actor in actors:
        if actor is None:
            continue
        try:
            ray.kill(actor, no_restart=True)
        except Exception:  # already gone, or Ray is shutting down
            pass


def node_id() -> str:
    """The Ray node id of this process (driver or actor)."""
    return ray.get_runtime_context().get_node_id()


def compact_indices(a) -> np.ndarray:
    """Indices in the narrowest of uint16, int32 and int64 that holds them, for the wire.

    Arm indices of up to 65,536 grasps fit 2 bytes: a 20,000-pull batch is then
    40 KB and travels inline (Ray sends arguments under 100 KB without the
    object store). Receivers widen them again.
    """
    a = np.asarray(a)
    if a.size == 0:
        return np.ascontiguousarray(a, dtype=np.uint16)
    lo, hi = int(a.min()), int(a.max())
    if lo >= 0 and hi <= np.iinfo(np.uint16).max:
        return np.ascontiguousarray(a, dtype=np.uint16)
    if lo >= np.iinfo(np.int32).min and hi <= np.iinfo(np.int32).max:
        return np.ascontiguousarray(a, dtype=np.int32)
    return np.ascontiguousarray(a, dtype=np.int64)
