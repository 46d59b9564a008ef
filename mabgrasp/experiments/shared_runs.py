"""Runs on the shared outcome table (the ``original`` protocol's sampling).

One run: build the object's problem, evaluate the ``(K, N)`` table once, and
let every policy replay it (:mod:`mabgrasp.experiments.replay`). Each curve is
read three ways on the checkpoint grid: the normalised P_F on the table truth
(the code's reading), the absolute simple regret on it (the code's Table I
criterion), and the normalised P_F on fresh samples (the winner's curse shown).
"""

from __future__ import annotations

import time

import numpy as np

from mabgrasp.experiments.replay import (
    SharedTableSource,
    fresh_truth,
    landscape,
    replay_policy,
    table_truth,
)
from mabgrasp.experiments.runs import checkpoints, run_problem, run_seed
from mabgrasp.experiments.study import StudyConfig


def make_planner(source, policy, horizon: int, *, seed: int, check_every: int,
                 init_pulls: int):
    """A planner with ``init_pulls`` pulls of every arm first, counted in t."""
    from mabgrasp.planning.planner import Planner, build_stopping

    return Planner(source, policy, build_stopping(horizon), seed=seed, check_every=check_every,
                   init_pulls=int(init_pulls))


def shared_table(problem, cfg: StudyConfig, seed: int):
    """The sampler, the ``(K, N)`` table in replay order and its truth ``(K,)``."""
    sampler = problem.sampler(seed)
    table = sampler.outcome_table(cfg.table_samples)
    truth = table_truth(table.outcomes)  # row sums: the same in either order
    if cfg.order == "misleading":
        table = table.misleading(top=cfg.n_grasps // 2)
    return sampler, table.outcomes, truth


def play_all(cfg: StudyConfig, outcomes: np.ndarray, truth: np.ndarray, seed: int,
             problem=None) -> dict:
    """Every policy of ``cfg`` on one table (of ``problem``: its grasp features reach
    the policies); curves on the checkpoint grid."""
    grid = checkpoints(cfg)
    best_pf = float(truth.max())
    out = {}
    for spec in cfg.policies:
        horizon = min(spec.horizon or cfg.horizon, cfg.horizon)
        planner = make_planner(SharedTableSource(outcomes, problem), spec.make(), horizon,
                               seed=seed,
                               check_every=cfg.check_every, init_pulls=cfg.init_pulls)
        rep = replay_policy(planner, grid[grid <= horizon])
        valid = grid <= horizon
        best = np.full(grid.size, -1, dtype=np.int64)
        best[valid] = rep.best
        norm = np.full(grid.size, np.nan)
        norm[valid] = truth[rep.best] / best_pf
        regret = np.full(grid.size, np.nan)
        regret[valid] = best_pf - truth[rep.best]
        width = np.full(grid.size, np.nan)
        width[valid] = rep.ci_width
        wall = np.full(grid.size, np.nan)
        wall[valid] = rep.wall_s
        out[spec.label] = {"norm_pf": norm, "regret": regret, "ci_width": width, "best": best,
                           "wall_s": wall, "ended_at": rep.ended_at,
                           "decision_s": rep.decision_s, "sampling_s": rep.sampling_s,
                           "top10_share": _top_share(rep.pulls_per_arm, truth, 10)}
    return out


def _top_share(pulls: np.ndarray, truth: np.ndarray, top: int) -> float:
    """Share of all pulls spent on the ``top`` best grasps (the code's ``top_10``)."""
    order = np.argsort(-truth, kind="stable")
    return float(pulls[order[:top]].sum() / max(pulls.sum(), 1))


def run_one_shared(args) -> dict:
    """One run of a shared-table study (a :class:`StudyPool` job)."""
    cfg, i = args
    t0 = time.perf_counter()
    seed = run_seed(cfg, i)
    spec, problem = run_problem(cfg, i)
    sampler, outcomes, truth = shared_table(problem, cfg, seed)
    policies = play_all(cfg, outcomes, truth, seed, problem)
    out = {"index": i, "spec": spec, "truth": truth, "truth_best": float(truth.max()),
           "landscape": landscape(truth), "policies": policies}
    if cfg.fresh_top:
        lookup, fresh_best = fresh_lookup(sampler, truth, [p["best"] for p in policies.values()],
                                          cfg)
        for p in policies.values():
            p["norm_pf_fresh"] = fresh_curve(p["best"], lookup, fresh_best)
        leader = int(np.argmax(truth))
        out["fresh"] = {"best": fresh_best, "table_leader": lookup[leader],
                        "table_leader_on_table": float(truth[leader])}
    out["seconds"] = time.perf_counter() - t0
    return out


def fresh_lookup(sampler, truth: np.ndarray, held: list, cfg: StudyConfig):
    """Fresh-sample P_F of the ``cfg.fresh_top`` best grasps on the table and of
    every arm in ``held`` (arrays of arms, ``-1`` for none): ``({arm: P_F},
    best)``, the best over those arms (the fresh reading's denominator)."""
    top = np.argsort(-truth, kind="stable")[: cfg.fresh_top]
    arms = np.concatenate([top, *(b[b >= 0] for b in held)])
    fresh = fresh_truth(sampler, arms, cfg.table_samples, start=cfg.table_samples)
    lookup = dict(zip(fresh["arms"].tolist(), fresh["p_f"].tolist(), strict=True))
    return lookup, float(fresh["p_f"].max())


def fresh_curve(best: np.ndarray, lookup: dict, fresh_best: float) -> np.ndarray:
    """Normalised fresh P_F of the arm held at each checkpoint (NaN where none)."""
    return np.array([lookup[int(a)] / fresh_best if a >= 0 else np.nan for a in best])


def run_sweep_shared(args) -> dict:
    """Every Table I cell on one object (its problem built once): a job.

    ``args`` is ``(cfg, i, cells)``; each cell's uncertainty replaces the
    protocol's (the shape, GPIS and candidates do not depend on it).
    """
    from mabgrasp.experiments.setups import with_uncertainty

    cfg, i, cells = args
    t0 = time.perf_counter()
    seed = run_seed(cfg, i)
    spec, problem = run_problem(cfg, i)
    out = {"index": i, "spec": spec, "cells": []}
    for cell in cells:
        p = with_uncertainty(problem, cfg.protocol, cell.overrides)
        _, outcomes, truth = shared_table(p, cfg, seed)
        out["cells"].append({"landscape": landscape(truth),
                             "policies": play_all(cfg, outcomes, truth, seed, p)})
    out["seconds"] = time.perf_counter() - t0
    return out
