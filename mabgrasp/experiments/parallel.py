"""Running a study: its runs on a pool of Ray tasks (or in this process), each
result kept in the output folder and reused when asked for again."""

from __future__ import annotations

import os
import pickle
from dataclasses import replace
from pathlib import Path

from mabgrasp.errors import check_int
from mabgrasp.experiments.output import ensure_dir
from mabgrasp.experiments.runs import _run_one
from mabgrasp.experiments.study import StudyConfig


def _warm_policies(cfg: StudyConfig) -> None:
    """Let every policy build (or load) its disk caches once (Gittins' tables),
    before worker processes need them (:meth:`~mabgrasp.bandits.policies.Policy.warm`)."""
    for spec in cfg.policies:
        spec.make().warm()


class StudyPool:
    """Ray tasks shared by every study of one invocation.

    Each run (one object, every policy, its seed) is one Ray task
    (:class:`mabgrasp.distributed.tasks.TaskRunner`); runs are seeded by their
    index, so the results are the same whatever the worker count. Ray is
    started on first use (or the cluster at ``address`` joined) and stopped by
    :meth:`close`; use the pool as a context manager.

    Parameters
    ----------
    processes : int, optional
        Runs at once (default: the cluster's CPUs); 1 runs in this process,
        without Ray.
    address : str, optional
        Ray cluster to join (default: this process's Ray connection, else a
        local instance on 127.0.0.1 with this machine's CPUs).
    """

    def __init__(self, processes: int | None = None, *, address: str | None = None) -> None:
        if processes is not None:
            processes = check_int("processes", processes, 1)
        self.processes = processes
        self.address = address
        self._runner = None

    def map(self, fn, jobs: list):
        """``fn`` over ``jobs`` (``fn`` a module-level function), results in order,
        yielded as they complete in order."""
        if (self.processes == 1 and self.address is None) or len(jobs) <= 1:
            return map(fn, jobs)
        if self._runner is None:
            from mabgrasp.distributed.tasks import TaskRunner

            self._runner = TaskRunner(self.address, workers=self.processes)
        return self._runner.map(fn, jobs)

    def close(self) -> None:
        if self._runner is not None:
            self._runner.close()
            self._runner = None

    def __enter__(self) -> StudyPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def map_runs(
    pool: StudyPool,
    fn,
    jobs: list,
    keys: list,
    *,
    run_dir: Path | None = None,
    progress: bool = True,
    desc: str = "runs",
) -> list:
    """``fn`` over ``jobs`` on ``pool``, each result also kept in ``run_dir``.

    A job whose key has a stored result is not run again, so a reproduction
    stopped half-way resumes where it was (the store holds only the
    experiments' own outputs, never user input).

    Parameters
    ----------
    pool : StudyPool
    fn : callable
    jobs : list
    keys : list of str
        One stable text per job (what its result depends on); it is stored
        tagged with :data:`mabgrasp.version.RESULTS_VERSION`, so a result of
        another version is recomputed.
    run_dir : Path, optional
        Where per-run results are kept (off when None).
    """
    import hashlib

    from tqdm.auto import tqdm

    from mabgrasp.version import results_key

    keys = [results_key(k) for k in keys]
    results: list = [None] * len(jobs)
    paths = [None] * len(jobs)
    if run_dir is not None:
        run_dir = ensure_dir(run_dir)
        for n, key in enumerate(keys):
            paths[n] = run_dir / (hashlib.sha1(key.encode()).hexdigest()[:20] + ".pkl")
            try:
                with open(paths[n], "rb") as f:
                    stored, r = pickle.load(f)
                if stored == key:
                    results[n] = r
            except (OSError, pickle.UnpicklingError, EOFError, ValueError):
                pass
    todo = [n for n in range(len(jobs)) if results[n] is None]
    with tqdm(
        total=len(jobs), initial=len(jobs) - len(todo), desc=desc, unit="run", disable=not progress
    ) as bar:
        for n, r in zip(todo, pool.map(fn, [jobs[n] for n in todo]), strict=True):
            results[n] = r
            if paths[n] is not None:
                tmp = paths[n].with_suffix(".tmp")
                with open(tmp, "wb") as f:
                    pickle.dump((keys[n], r), f)
                tmp.replace(paths[n])
            bar.update()
    return results


def run_study(
    cfg: StudyConfig,
    *,
    processes: int | None = None,
    progress: bool = True,
    desc: str = "runs",
    pool: StudyPool | None = None,
    job=None,
    run_dir: Path | None = None,
) -> list:
    """All runs of a study, in run order.

    Parameters
    ----------
    cfg : StudyConfig
    processes : int, optional
        Worker processes when no ``pool`` is given (default: the CPU count, at
        most the number of runs).
    progress : bool
        tqdm progress bar over runs.
    pool : StudyPool, optional
        Reuse these worker processes.
    job : callable, optional
        ``job((cfg, i)) -> dict``, the work of one run (default: the hybrid
        replay/live study; the shared-table study passes its own).
    run_dir : Path, optional
        Keep each run's result there and reuse it (see :func:`map_runs`); a run
        does not depend on ``cfg.runs``, so a longer study reuses a shorter one's.
    """
    _warm_policies(cfg)
    jobs = [(cfg, i) for i in range(cfg.runs)]
    base = replace(cfg, runs=1).key()
    keys = [f"{base}|{i}" for i in range(cfg.runs)]
    own = pool is None
    if own:
        pool = StudyPool(min(processes or os.cpu_count() or 1, cfg.runs))
    try:
        return map_runs(
            pool, job or _run_one, jobs, keys, run_dir=run_dir, progress=progress, desc=desc
        )
    finally:
        if own:
            pool.close()


def study_job(cfg: StudyConfig):
    """The work of one run of ``cfg`` (shared table or hybrid replay)."""
    if cfg.shared_table:
        from mabgrasp.experiments.shared_runs import run_one_shared

        return run_one_shared
    return None


def _cached(key: str, ctx: dict, name: str, compute):
    """``compute()``'s results from ``out/.name.pkl`` if made under ``key`` (and this
    :data:`~mabgrasp.version.RESULTS_VERSION`), else computed and stored (the cache
    is the experiments' own output, never user input)."""
    from mabgrasp.version import results_key

    key = results_key(key)
    path = ctx["out"] / f".{name}.pkl"
    if path.exists():
        try:
            with open(path, "rb") as f:
                stored, results = pickle.load(f)
            if stored == key:
                return results
        except (OSError, pickle.UnpicklingError, EOFError, ValueError):
            pass
    results = compute()
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump((key, results), f)
    tmp.replace(path)
    return results


def _cached_study(cfg: StudyConfig, ctx: dict, name: str) -> list:
    """The study's results from ``out/.name.pkl`` if made with this config, else run."""
    return _cached(
        cfg.key(),
        ctx,
        name,
        lambda: run_study(
            cfg,
            progress=ctx["progress"],
            desc=name,
            pool=ctx["pool"],
            job=study_job(cfg),
            run_dir=ctx["out"] / ".runs",
        ),
    )
