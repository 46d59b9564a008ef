"""One run of the paper's experiments (Laskey et al., Sec. VI).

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

import time

import numpy as np

from mabgrasp.experiments.study import StudyConfig

#: Pull index at which the ground-truth block starts (far beyond any plan).
TRUTH_START = 1 << 40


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

    @property
    def problem(self):
        """The grasp problem behind the sampler (its candidates are the grasp
        features of the correlated policies), or None."""
        return getattr(self.sampler, "problem", None)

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
    from mabgrasp.models.registry import builtin_names, input_files

    if dataset is None:
        return builtin_names()
    return [str(p) for p in input_files(dataset)]


def run_seed(cfg: StudyConfig, i: int) -> int:
    return int(cfg.seed) * 100_003 + int(i)


def run_object(cfg: StudyConfig, i: int) -> str:
    """The object of run ``i``: drawn at random (seeded by the run) from the dataset."""
    objects = object_list(cfg.dataset)
    rng = np.random.default_rng([run_seed(cfg, i), 17])
    return objects[int(rng.integers(0, len(objects)))]


def run_problem(cfg: StudyConfig, i: int):
    """``(spec, problem)`` of run ``i`` under the study's protocol."""
    from mabgrasp.experiments.setups import build_run_problem

    spec = run_object(cfg, i)
    return spec, build_run_problem(cfg.protocol, spec, n_grasps=cfg.n_grasps,
                                   seed=run_seed(cfg, i), overrides=cfg.uncertainty)


def prepare_run(cfg: StudyConfig, i: int):
    """Problem, ground truth and replay source of run ``i``.

    Returns
    -------
    dict with ``spec``, ``problem``, ``truth`` (K,), ``truth_se`` (K,), ``source``.
    """
    spec, problem = run_problem(cfg, i)
    seed = run_seed(cfg, i)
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
    from mabgrasp.planning.planner import Planner, build_stopping

    t0 = time.perf_counter()
    run = prepare_run(cfg, i)
    truth = run["truth"]
    grid = checkpoints(cfg)
    out = {"index": i, "spec": run["spec"], "truth_best": float(truth.max()), "truth": truth,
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
