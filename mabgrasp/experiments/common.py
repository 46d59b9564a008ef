"""Shared machinery of the paper's experiments (Laskey et al., Sec. VI).

A *run* is one object drawn at random from a dataset, with ``K`` candidate
grasps, brute-force ground truth, and every policy planning on it. Runs are
independent and seeded by their index, so they are spread over processes and
give the same numbers whatever the process count.

Pulls are replayed from a precomputed outcome table for the first
``play_samples`` pulls of every arm and drawn live from the reproducible sampler
after that (:class:`HybridSource`): the law is the same as live sampling, and
most pulls cost a table lookup. Ground truth comes from a separate block of
pull indices, so the planner never sees the samples it is judged by.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from mabgrasp.errors import ConfigError, check_int

#: Pull index at which the ground-truth block starts (far beyond any plan).
TRUTH_START = 1 << 40


@dataclass(frozen=True)
class PolicySpec:
    """A policy as the experiments name it: ``name`` plus keyword arguments."""

    label: str
    name: str
    kwargs: tuple = ()
    horizon: int | None = None

    def make(self):
        from mabgrasp.bandits.registry import make_policy

        return make_policy(self.name, **dict(self.kwargs))


def paper_policies(gammas=(0.98, 0.99), adaptive_horizon: int | None = None) -> tuple:
    """The paper's four policies (Gittins at each ``gamma``) and the best-arm ones.

    ``adaptive_horizon`` caps the runs of the adaptive policies (everything but
    uniform allocation and pruning, which need the longest runs and cost least
    per pull); their curves end there.
    """
    h = adaptive_horizon
    specs = [PolicySpec("uniform", "uniform"), PolicySpec("pruning", "pruning"),
             PolicySpec("thompson", "thompson", horizon=h)]
    specs += [PolicySpec(f"gittins {g}", "gittins", (("gamma", g),), horizon=h) for g in gammas]
    specs += [PolicySpec(n, n, horizon=h) for n in ("ttts", "bayes-ucb", "kl-lucb")]
    return tuple(specs)


@dataclass(frozen=True)
class StudyConfig:
    """One set of runs.

    Parameters
    ----------
    runs : int
        Objects (the paper: 100).
    n_grasps : int
        Candidates per object (the paper: 1000).
    horizon : int
        Pulls per policy run.
    truth_samples : int
        Brute-force samples per grasp for ground truth (the paper: 100).
    refine_arms, refine_samples : int
        The ``refine_arms`` grasps that lead on those samples are estimated
        afresh from ``refine_samples`` more (see :func:`ground_truth`). The
        maximum of K noisy estimates overstates the best P_F (the winner's
        curse: with 1000 samples per grasp by about two standard errors, some
        5% at P_F = 0.5), and it is the denominator of every normalised P_F.
        0 turns it off.
    play_samples : int
        Replayed pulls per arm before live sampling takes over.
    dataset : str or None
        Folder of silhouettes; None uses the built-in shapes.
    seed : int
    uncertainty : tuple
        Overrides of :class:`~mabgrasp.uncertainty.Uncertainty` fields.
    policies : tuple of PolicySpec
    order : {"natural", "misleading"}
        Replay order of the table (``misleading`` is the paper's Fig. 6).
    check_every : int
        Pulls between trace points.
    """

    runs: int = 100
    n_grasps: int = 1000
    horizon: int = 40_000
    truth_samples: int = 1000
    refine_arms: int = 24
    refine_samples: int = 8000
    play_samples: int = 300
    dataset: str | None = None
    seed: int = 0
    uncertainty: tuple = ()
    policies: tuple = field(default_factory=paper_policies)
    order: str = "natural"
    check_every: int = 100

    def __post_init__(self):
        for name, low in (("runs", 1), ("n_grasps", 1), ("horizon", 1), ("truth_samples", 1),
                          ("play_samples", 1), ("check_every", 1), ("refine_arms", 0),
                          ("refine_samples", 0)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))
        if self.order not in ("natural", "misleading"):
            raise ConfigError(f"order must be 'natural' or 'misleading', got {self.order!r}")

    def key(self) -> str:
        """Stable text of the configuration, used to reuse cached results."""
        d = asdict(self)
        d["policies"] = [(p.label, p.name, list(p.kwargs)) for p in self.policies]
        return repr(sorted(d.items()))


class HybridSource:
    """Replay ``table`` for pull indices below its width, the live sampler beyond.

    Parameters
    ----------
    table : OutcomeTable
    sampler : RewardSampler
    """

    def __init__(self, table, sampler) -> None:
        self.table = table
        self.sampler = sampler
        self.width = table.outcomes.shape[1]

    @property
    def n_arms(self) -> int:
        return self.table.n_arms

    def pull(self, arms, pulls):
        arms = np.asarray(arms, dtype=np.int64)
        pulls = np.asarray(pulls, dtype=np.int64)
        inside = pulls < self.width
        if inside.all():
            return self.table.outcomes[arms, pulls].astype(np.uint8)
        out = np.empty(arms.size, dtype=np.uint8)
        out[inside] = self.table.outcomes[arms[inside], pulls[inside]]
        out[~inside] = self.sampler.pull(arms[~inside], pulls[~inside])
        return out

    def rewards_ahead(self, arms, starts, width: int):
        """The replayed part ahead: ``(n, width) uint8`` rewards and valid
        lengths ``(n,)`` (0 where the live sampler takes over)."""
        arms = np.asarray(arms, dtype=np.int64).ravel()
        starts = np.asarray(starts, dtype=np.int64).ravel()
        lengths = np.clip(self.width - starts, 0, width)
        j = np.minimum(starts[:, None] + np.arange(width)[None, :], self.width - 1)
        return self.table.outcomes[arms[:, None], j].astype(np.uint8), lengths


def object_list(dataset: str | None) -> list:
    """Shape specs to draw objects from: image paths, or built-in names."""
    if dataset is None:
        from mabgrasp.shapes import builtin_names

        return builtin_names()
    from mabgrasp.shapes import dataset_files

    return [str(p) for p in dataset_files(dataset)]


def run_seed(cfg: StudyConfig, i: int) -> int:
    return int(cfg.seed) * 100_003 + int(i)


def prepare_run(cfg: StudyConfig, i: int):
    """Problem, ground truth and replay source of run ``i``.

    Returns
    -------
    dict with ``spec``, ``problem``, ``truth`` (K,), ``truth_se`` (K,), ``source``.
    """
    import warnings

    from mabgrasp.problem import build_problem
    from mabgrasp.shapes import resolve_shape
    from mabgrasp.uncertainty import Uncertainty

    objects = object_list(cfg.dataset)
    seed = run_seed(cfg, i)
    rng = np.random.default_rng([seed, 17])
    spec = objects[int(rng.integers(0, len(objects)))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        shape = resolve_shape(spec)
    problem = build_problem(shape, n_grasps=cfg.n_grasps, seed=seed,
                            uncertainty=Uncertainty(**dict(cfg.uncertainty)))
    sampler = problem.sampler(seed)
    p_f, std_err = ground_truth(sampler, cfg.truth_samples, cfg.refine_arms, cfg.refine_samples)
    table = sampler.outcome_table(cfg.play_samples)
    if cfg.order == "misleading":
        table = table.misleading(top=cfg.n_grasps // 2)
    return {"spec": spec, "problem": problem, "truth": p_f, "truth_se": std_err,
            "source": HybridSource(table, sampler)}


def ground_truth(sampler, n_samples: int, refine_arms: int, refine_samples: int,
                 max_rounds: int = 4):
    """Brute-force P_F of every grasp, with the leaders re-estimated.

    ``n_samples`` pulls of every arm from the truth block rank the arms; the
    ``refine_arms`` leaders are then estimated afresh from ``refine_samples``
    further pulls (the next indices of the block) alone, so that being chosen
    for leading on the first samples biases nothing. When a not yet refined
    arm then leads, the next ``refine_arms`` get the same, up to ``max_rounds``
    times.

    Returns
    -------
    p_f, std_err : (K,) float64
    """
    first = sampler.brute_force(n_samples, start=TRUTH_START)
    p_f, std_err = first.p_f.copy(), first.std_err.copy()
    k = min(int(refine_arms), p_f.size)
    if not (k and refine_samples):
        return p_f, std_err
    refined = np.zeros(p_f.size, dtype=bool)
    ranked = np.argsort(-first.p_f, kind="stable")
    for r in range(max_rounds):
        top = ranked[r * k:(r + 1) * k]
        if top.size == 0:
            break
        more = sampler.brute_force(refine_samples, arms=top, start=TRUTH_START + n_samples)
        p_f[top], std_err[top] = more.p_f, more.std_err
        refined[top] = True
        if refined[int(np.argmax(p_f))]:
            break
    return p_f, std_err


def checkpoints(cfg: StudyConfig) -> np.ndarray:
    """The common pull grid of all curves: ``check_every, 2 check_every, ...``."""
    return np.arange(cfg.check_every, cfg.horizon + 1, cfg.check_every, dtype=np.int64)


def _run_one(args) -> dict:
    cfg, i = args
    from mabgrasp.planner import Planner, build_stopping

    t0 = time.perf_counter()
    run = prepare_run(cfg, i)
    truth = run["truth"]
    grid = checkpoints(cfg)
    out = {"index": i, "spec": run["spec"], "truth_best": float(truth.max()),
           "truth_se_best": float(run["truth_se"][int(np.argmax(truth))]), "policies": {}}
    for spec in cfg.policies:
        horizon = min(spec.horizon or cfg.horizon, cfg.horizon)
        planner = Planner(run["source"], spec.make(), build_stopping(horizon),
                          seed=run_seed(cfg, i), check_every=cfg.check_every)
        res = planner.run()
        tr = res.trace
        # Trace rows are at multiples of check_every (row 0 is the prior); past a
        # policy's own horizon its curves are NaN.
        valid = grid <= horizon
        idx = np.searchsorted(tr["pulls"], grid[valid])
        best = np.full(grid.size, -1, dtype=np.int64)
        best[valid] = tr["best"][idx]
        norm = np.full(grid.size, np.nan)
        norm[valid] = truth[best[valid]] / max(truth.max(), 1e-12)
        width = np.full(grid.size, np.nan)
        width[valid] = (tr["ci_high"] - tr["ci_low"])[idx]
        wall = np.full(grid.size, np.nan)
        wall[valid] = tr["wall_s"][idx]
        out["policies"][spec.label] = {
            "norm_pf": norm, "ci_width": width, "best": best, "wall_s": wall,
            "decision_s": res.decision_s, "sampling_s": res.sampling_s,
        }
    out["seconds"] = time.perf_counter() - t0
    return out


def _warm_gittins(cfg: StudyConfig) -> None:
    """Build (or load) the Gittins tables once, before worker processes need them."""
    from mabgrasp.bandits.gittins import load_table

    for spec in cfg.policies:
        if spec.name == "gittins":
            load_table(dict(spec.kwargs).get("gamma", 0.98))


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


def run_study(cfg: StudyConfig, *, processes: int | None = None, progress: bool = True,
              desc: str = "runs", pool: StudyPool | None = None) -> list:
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
    """
    from tqdm.auto import tqdm

    _warm_gittins(cfg)
    jobs = [(cfg, i) for i in range(cfg.runs)]
    own = pool is None
    if own:
        pool = StudyPool(min(processes or os.cpu_count() or 1, cfg.runs))
    results = []
    try:
        with tqdm(total=cfg.runs, desc=desc, unit="run", disable=not progress) as bar:
            for r in pool.map(_run_one, jobs):
                results.append(r)
                bar.update()
    finally:
        if own:
            pool.close()
    return results


def stack(results: list, label: str, key: str) -> np.ndarray:
    """``(runs, T)`` array of one per-checkpoint quantity of one policy."""
    return np.stack([r["policies"][label][key] for r in results])


def pulls_to_mean_within(grid: np.ndarray, curves: np.ndarray, tol: float = 0.03) -> float:
    """First checkpoint from which the mean normalised P_F stays >= 1 - tol
    (up to the last checkpoint the curves reach)."""
    keep = ~np.isnan(curves).any(axis=0)
    grid, curves = grid[keep], curves[:, keep]
    mean = curves.mean(axis=0)
    ok = mean >= 1.0 - tol
    if not ok[-1]:
        return math.inf
    bad = np.flatnonzero(~ok)
    return float(grid[0 if bad.size == 0 else bad[-1] + 1])


def per_run_within(grid: np.ndarray, curves: np.ndarray, tol: float = 0.03) -> np.ndarray:
    """Per run: first checkpoint after which that run stays within ``tol``."""
    keep = ~np.isnan(curves).any(axis=0)
    grid, curves = grid[keep], curves[:, keep]
    out = np.full(curves.shape[0], np.inf)
    for r in range(curves.shape[0]):
        ok = curves[r] >= 1.0 - tol
        if ok[-1]:
            bad = np.flatnonzero(~ok)
            out[r] = grid[0 if bad.size == 0 else bad[-1] + 1]
    return out


def with_overrides(cfg: StudyConfig, **kw) -> StudyConfig:
    return replace(cfg, **kw)


def ensure_dir(path: str | Path) -> Path:
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write a text file through a temporary file and a rename."""
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)
    return path
