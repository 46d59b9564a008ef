"""Benchmark of the bandit layer (issue: bandits). Prints figures.

* policy overhead per pull at K = 1000 (decision time and bookkeeping: the arms
  are synthetic, so sampling costs next to nothing; Thompson and top-two
  Thompson run on the planner's fused path there);
* the correlated policies (issue 15) at K = 1000 on the candidate grasps of a
  Kimia-99 shape (the kernel's neighbours are those of a real problem), and
  their neighbour lists' build time and memory at K = 1000 and 100,000;
* the whole ``mabgrasp plan`` on one Kimia-99 shape, 1000 grasps, T_s = 10,000,
  as a fresh process (start-up included), against the paper's ~31 ms/iteration.

    python experiments/bench_policies.py
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time

import numpy as np
from paths import KIMIA99

from mabgrasp.bandits import BernoulliArms, make_policy
from mabgrasp.planning.planner import Planner, build_stopping

SHAPE = KIMIA99 / "trainimage1_1.png"


def policy_overhead(name: str, pulls: int = 10_000, k: int = 1000, **kw) -> float:
    rng = np.random.default_rng(0)
    arms = BernoulliArms(rng.beta(2, 5, size=k), seed=0)
    Planner(arms, make_policy(name, **kw), build_stopping(500), seed=0).run()  # JIT, tables
    r = Planner(arms, make_policy(name, **kw), build_stopping(pulls), seed=1).run()
    return 1e6 * r.decision_s / r.pulls


def correlated_overhead(name: str, features, pulls: int = 10_000, repeats: int = 3) -> float:
    """As :func:`policy_overhead`, the policy given the grasp features: the best
    of ``repeats`` identical runs (this shared machine only ever adds time)."""
    rng = np.random.default_rng(0)
    arms = BernoulliArms(rng.beta(2, 5, size=features.n_arms), seed=0)
    times = []
    for seed, budget in ((0, 500),) + ((1, pulls),) * repeats:  # the first run compiles
        pol = make_policy(name)
        pol.set_features(features)
        r = Planner(arms, pol, build_stopping(budget), seed=seed).run()
        times.append(1e6 * r.decision_s / r.pulls)
    return min(times[1:])


def correlated_section() -> None:
    from dataclasses import replace

    from mabgrasp.bandits.correlated import DEFAULT_KERNEL
    from mabgrasp.bandits.similarity import GraspFeatures, neighbour_lists
    from mabgrasp.planar.grasps import sample_candidates
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import load_shape

    problem = build_problem(load_shape(SHAPE), n_grasps=1000, seed=0)
    feats = GraspFeatures(problem.candidates.centers, problem.candidates.angles)
    print(f"correlated policies at K = 1000 on the candidates of {SHAPE.name} "
          f"(decision + bookkeeping, 10,000 pulls, best of 3):")
    for name in ("thompson-corr", "ttts-corr", "dexnet"):
        us = correlated_overhead(name, feats)
        print(f"  {name:13s} {us:8.1f} us/pull  (target <= 15 us)")
    k0 = DEFAULT_KERNEL
    print(f"neighbour lists (the correlated policies' kernel: position {k0.position}, l_c = "
          f"{k0.center_scale} cells, l_psi = {k0.angle_scale} rad, tol = {k0.tol}):")
    for k, cap in ((1000, None), (100_000, None), (100_000, 128)):
        cand = sample_candidates(problem.gpis.mean, k, np.random.default_rng(1))
        x = GraspFeatures(cand.centers, cand.angles)
        cfg = replace(DEFAULT_KERNEL, max_neighbors=cap)
        neighbour_lists(cfg, GraspFeatures(x.centers[:50], x.angles[:50]))  # compile
        best = np.inf
        for _ in range(1 if k > 1000 else 5):
            t = time.perf_counter()
            lists = neighbour_lists(cfg, x)
            best = min(best, time.perf_counter() - t)
        target = "<= 0.1 s" if k == 1000 else "<= 5 s"
        print(f"  K = {k:>7,d}, max_neighbors = {cap}: {best:.3f} s (target {target}), "
              f"{lists.mean_degree():.1f} neighbours a row, {lists.nbytes / 2**20:.1f} MiB")


def main() -> None:
    print(f"machine: {os.cpu_count()} cores, {platform.machine()}, python "
          f"{platform.python_version()}")
    print("policy overhead per pull at K = 1000 over 10,000 pulls (decision + bookkeeping):")
    for name in ("uniform", "pruning", "thompson", "gittins", "ttts", "bayes-ucb", "kl-lucb",
                 "halving"):
        us = policy_overhead(name)
        note = "  (target <= 10 us)" if name == "thompson" else ""
        print(f"  {name:10s} {us:8.1f} us/pull{note}")
    if SHAPE.exists():
        correlated_section()
    if SHAPE.exists():
        cmd = [sys.executable, "-m", "mabgrasp.cli.main", "plan", str(SHAPE), "--grasps", "1000",
               "--max-pulls", "10000", "--json"]
        subprocess.run(cmd, check=True, capture_output=True)  # warm the numba cache
        walls, loops = [], []
        for _ in range(3):
            t = time.perf_counter()
            out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
            walls.append(time.perf_counter() - t)
            loops.append(json.loads(out))
        best = loops[int(np.argmin(walls))]
        print(f"mabgrasp plan {SHAPE.name} --grasps 1000 --max-pulls 10000: "
              f"{min(walls):.2f} s wall, start-up included (target <= 2 s; paper: "
              f"~31 ms x 10,000 = 310 s)")
        print(f"  its planning loop: {best['wall_s']:.2f} s = fused numba loop (decisions and "
              f"the rewards evaluated in it) {1e6 * best['decision_s'] / best['pulls']:.1f} "
              f"us/pull + Python-side sampling (new shape grids) "
              f"{1e6 * best['sampling_s'] / best['pulls']:.1f} us/pull")


if __name__ == "__main__":
    main()
