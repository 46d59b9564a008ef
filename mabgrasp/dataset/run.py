"""Planning a dataset: which objects are left, and where they are planned.

:func:`plan_many` expands the paths, skips the objects a result store already
holds and hands the rest to Ray (:mod:`mabgrasp.distributed.objects`, one task
per object). When nothing is left, or one object is left and no cluster was
named, Ray is neither imported nor started: a rerun with nothing to do, or a
one-object dataset, takes the time of its object alone (a local Ray instance
takes seconds to start). The answer of an object does not depend on where it
is planned (see :func:`~mabgrasp.dataset.tasks.plan_object`).
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mabgrasp.dataset.tasks import (
    ObjectOutcome,
    ObjectTask,
    PlanConfig,
    expand_paths,
    make_task,
    plan_object,
)
from mabgrasp.errors import ConfigError

__all__ = ["RunCounts", "display_name", "plan_many"]


@dataclass
class RunCounts:
    """What a :func:`plan_many` run skipped and where it planned (filled as it runs).

    Attributes
    ----------
    objects : int
        Objects the paths name.
    skipped : int
        Objects already in the store, not planned again.
    stored_failures : int
        Of those, objects whose stored line is a failure (retried only with
        ``retry_failed``).
    ray : bool
        The objects were planned on Ray (False: in this process, or nothing
        was left to plan).
    """

    objects: int = 0
    skipped: int = 0
    stored_failures: int = 0
    ray: bool = False


def _check_paths(paths) -> None:
    if paths is None or not isinstance(paths, str | os.PathLike | Iterable):
        raise ConfigError(f"paths must be a path, a shape name or a list of them, "
                          f"got {paths!r}")


def plan_many(paths: str | os.PathLike[str] | Iterable, config: PlanConfig | None = None, *,
              address: str | None = None, workers: int | None = None,
              store=None, progress: bool = False, max_retries: int | None = None,
              runner=None, retry_failed: bool = False, counts: RunCounts | None = None,
              **config_kwargs) -> Iterator[ObjectOutcome]:
    """Plan many objects; yield their outcomes in completion order.

    Parameters
    ----------
    paths : path, or iterable of paths / built-in shape names
        Folders stand for their image files, subfolders included (see
        :func:`~mabgrasp.dataset.tasks.expand_paths`).
    config : PlanConfig, optional
        How every object is planned; default ``PlanConfig(**config_kwargs)``.
    address : str, optional
        Ray cluster to join; default: this process's connection, else a local
        instance on 127.0.0.1 with this machine's CPUs, stopped at the end.
        Without an address (and without ``runner``) a single object left to
        plan is planned in this process, without Ray.
    workers : int, optional
        Objects planned at once (default: the cluster's CPUs).
    store : ResultStore or path, optional
        Write each outcome there (durably, before yielding it) and skip the
        objects it already holds; a path is opened and closed here.
    progress : bool
        tqdm bar over objects, with ETA.
    max_retries : int, optional
        Re-runs of an object whose worker or node died (default: the task
        runner's).
    runner : TaskRunner, optional
        Reuse a started runner (its address and workers win); the objects then
        always run on it.
    retry_failed : bool
        Plan again the objects whose stored line is a failure (their new line
        is appended and becomes the current one).
    counts : RunCounts, optional
        Filled with what the run skipped (for a caller's summary).
    **config_kwargs
        :class:`PlanConfig` fields when ``config`` is omitted.

    Yields
    ------
    ObjectOutcome
        ``outcome.result`` is :meth:`PlanResult.to_dict` of the plan, or None
        with ``error_type``/``error`` set for an object that failed (a corrupt
        image, or a task lost beyond its retries). Skipped objects are not
        yielded.

    Raises
    ------
    ConfigError
        ``paths`` is not a path or a list of them, or names no object.

    Examples
    --------
    >>> for out in mabgrasp.plan_many("shapes/", n_grasps=200, max_pulls=2000):
    ...     print(out.task.path, out.result and out.result["p_f"])   # doctest: +SKIP
    """
    from mabgrasp.dataset.store import ResultStore

    _check_paths(paths)
    cfg = config if config is not None else PlanConfig(**config_kwargs)
    if not isinstance(cfg, PlanConfig):
        raise ConfigError(f"config must be a PlanConfig, got {type(cfg).__name__}")
    keys = expand_paths(paths)
    if not keys:
        raise ConfigError("paths names no object to plan")
    n = counts if counts is not None else RunCounts()
    n.objects = len(keys)
    own_store = store is not None and not isinstance(store, ResultStore)
    st = ResultStore(store) if own_store else store
    bar = None
    outcomes: Iterable[ObjectOutcome] = ()
    try:
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(keys), unit="obj", desc="objects", dynamic_ncols=True)
        h = cfg.hash()
        failed = {"failed": 0}

        def tasks() -> Iterator[ObjectTask]:
            for i, key in enumerate(keys):
                task = make_task(i, key, cfg)
                if st is not None and st.is_done(task.path, task.sha256, h):
                    stored_failure = st.is_failed(task.path, task.sha256, h)
                    if not (retry_failed and stored_failure):
                        n.skipped += 1
                        n.stored_failures += stored_failure
                        if bar is not None:
                            bar.update()
                        continue
                yield task

        todo = tasks()
        first = [t for _, t in zip(range(2), todo, strict=False)]
        if not first:
            return
        if len(first) == 1 and address is None and runner is None:
            outcomes = [plan_object(first[0])]
        else:
            import itertools

            from mabgrasp.distributed.objects import run_tasks

            n.ray = True
            outcomes = run_tasks(itertools.chain(first, todo), address=address,
                                 workers=workers, max_retries=max_retries, runner=runner)
        for out in outcomes:
            if st is not None:
                st.append(out)
            if bar is not None:
                failed["failed"] += not out.ok
                bar.set_postfix(failed, refresh=False)
                bar.update()
            yield out
    finally:
        close = getattr(outcomes, "close", None)
        if close is not None:
            close()  # the Ray run's own cleanup (its tasks, its local instance) first
        if bar is not None:
            bar.close()
        if own_store:
            st.close()


def display_name(path: str) -> str:
    """File name of an object key (a built-in name stays as it is)."""
    return Path(path).name if os.sep in path else path
