"""Object-parallel planning: every object of a dataset is one Ray task.

A task plans one object from its file to its answer (shape, GPIS, candidates
and the serial plan; :func:`mabgrasp.dataset.tasks.plan_object`), the fastest path
for one object; the cluster's CPUs plan that many objects at once. The answer
of an object depends on its file and the :class:`~mabgrasp.dataset.tasks.PlanConfig`
only, so it is the same on any node, for any worker count, and after a task was
re-run because its worker or node died.

With a :class:`~mabgrasp.dataset.store.ResultStore`, each outcome is written durably
before it is handed on, and objects already in the store (same path, file
sha256 and config hash) are not planned again.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from mabgrasp.dataset.tasks import (
    ObjectOutcome,
    ObjectTask,
    PlanConfig,
    expand_paths,
    make_task,
    plan_object,
)
from mabgrasp.distributed.ray_helpers import node_id
from mabgrasp.distributed.tasks import DEFAULT_RETRIES, TaskFailure, TaskRunner
from mabgrasp.errors import one_line

__all__ = ["plan_many", "plan_object_task"]


def plan_object_task(task: ObjectTask) -> ObjectOutcome:
    """The body of an object task: :func:`plan_object` tagged with the Ray node."""
    return plan_object(task, node=node_id())


def _lost(task: ObjectTask, failure: TaskFailure) -> ObjectOutcome:
    return ObjectOutcome(task=task, result=None, error_type=failure.error_type,
                         error=one_line(failure.error or failure.error_type, 300), wall_s=0.0,
                         node="", pid=0)


def plan_many(paths: str | os.PathLike[str] | Iterable, config: PlanConfig | None = None, *,
              address: str | None = None, workers: int | None = None,
              store=None, progress: bool = False, max_retries: int = DEFAULT_RETRIES,
              runner: TaskRunner | None = None, **config_kwargs) -> Iterator[ObjectOutcome]:
    """Plan many objects on Ray; yield their outcomes in completion order.

    Parameters
    ----------
    paths : path, or iterable of paths / built-in shape names
        Folders stand for their image files (see
        :func:`~mabgrasp.dataset.tasks.expand_paths`).
    config : PlanConfig, optional
        How every object is planned; default ``PlanConfig(**config_kwargs)``.
    address : str, optional
        Ray cluster to join; default: this process's connection, else a local
        instance on 127.0.0.1 with this machine's CPUs, stopped at the end.
    workers : int, optional
        Objects planned at once (default: the cluster's CPUs).
    store : ResultStore or path, optional
        Write each outcome there (durably, before yielding it) and skip the
        objects it already holds; a path is opened and closed here.
    progress : bool
        tqdm bar over objects, with ETA.
    max_retries : int
        Re-runs of an object whose worker or node died.
    runner : TaskRunner, optional
        Reuse a started runner (its address and workers win).
    **config_kwargs
        :class:`PlanConfig` fields when ``config`` is omitted.

    Yields
    ------
    ObjectOutcome
        ``outcome.result`` is :meth:`PlanResult.to_dict` of the plan, or None
        with ``error_type``/``error`` set for an object that failed (a corrupt
        image, or a task lost beyond its retries). Skipped objects are not
        yielded.

    Examples
    --------
    >>> for out in mabgrasp.plan_many("shapes/", n_grasps=200, max_pulls=2000):
    ...     print(out.task.path, out.result and out.result["p_f"])   # doctest: +SKIP
    """
    from mabgrasp.dataset.store import ResultStore

    cfg = config if config is not None else PlanConfig(**config_kwargs)
    keys = expand_paths(paths)
    own_store = store is not None and not isinstance(store, ResultStore)
    st = ResultStore(store) if own_store else store
    own_runner = runner is None
    run = runner or TaskRunner(address, workers=workers, max_retries=max_retries)
    bar = None
    try:
        run.start()
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(keys), unit="obj", desc="objects", dynamic_ncols=True)
        h = cfg.hash()
        counts = {"skipped": 0, "failed": 0}

        def tasks() -> Iterator[ObjectTask]:
            for i, key in enumerate(keys):
                task = make_task(i, key, cfg)
                if st is not None and st.is_done(task.path, task.sha256, h):
                    counts["skipped"] += 1
                    if bar is not None:
                        bar.update()
                    continue
                yield task

        for task, value in run.imap_unordered(plan_object_task, tasks()):
            out = _lost(task, value) if isinstance(value, TaskFailure) else value
            if st is not None:
                st.append(out)
            if bar is not None:
                counts["failed"] += not out.ok
                bar.set_postfix(counts, refresh=False)
                bar.update()
            yield out
    finally:
        if bar is not None:
            bar.close()
        if own_runner:
            run.close()
        if own_store:
            st.close()


def display_name(path: str) -> str:
    """File name of an object key (a built-in name stays as it is)."""
    return Path(path).name if os.sep in path else path
