"""Benchmark of the bandit layer (issue: bandits). Prints figures.

* policy overhead per pull at K = 1000 (decision time and bookkeeping: the arms
  are synthetic, so sampling costs next to nothing; Thompson and top-two
  Thompson run on the planner's fused path there);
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
from pathlib import Path

import numpy as np

from mabgrasp.bandits import BernoulliArms, make_policy
from mabgrasp.planner import Planner, build_stopping

SHAPE = Path(__file__).resolve().parents[1].parent / "shared/data/kimia99/trainimage1_1.png"


def policy_overhead(name: str, pulls: int = 10_000, k: int = 1000, **kw) -> float:
    rng = np.random.default_rng(0)
    arms = BernoulliArms(rng.beta(2, 5, size=k), seed=0)
    Planner(arms, make_policy(name, **kw), build_stopping(500), seed=0).run()  # JIT, tables
    r = Planner(arms, make_policy(name, **kw), build_stopping(pulls), seed=1).run()
    return 1e6 * r.decision_s / r.pulls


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
        cmd = [sys.executable, "-m", "mabgrasp.cli", "plan", str(SHAPE), "--grasps", "1000",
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
