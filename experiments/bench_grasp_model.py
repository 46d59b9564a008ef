"""Benchmark of the grasp-quality model (issue: grasp model). Prints figures.

Runs on one core (BLAS limited to one thread before numpy loads). Compare the
ratios printed in one run: this machine is shared and noisy.

    python experiments/bench_grasp_model.py [--shape PATH]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from paths import KIMIA99  # noqa: E402

from mabgrasp.planar.problem import build_problem  # noqa: E402
from mabgrasp.planar.quality.reward import evaluate_batch  # noqa: E402
from mabgrasp.planar.shapes import builtin_shape, load_shape  # noqa: E402

PAPER_S_PER_SAMPLE = 0.030
DEFAULT_SHAPE = KIMIA99 / "trainimage1_1.png"


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shape", default=str(DEFAULT_SHAPE))
    args = ap.parse_args()
    shape = load_shape(args.shape) if Path(args.shape).exists() else builtin_shape("fish")
    print(f"machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}; one core used")
    print(f"shape: {shape.name} at M = {shape.grid_size}")

    build_problem(shape, n_grasps=1000, seed=0)  # warm caches and JIT
    t_gpis = best_of(lambda: build_problem(shape, n_grasps=1000, seed=0))
    problem = build_problem(shape, n_grasps=1000, seed=0)
    print(f"GPIS build (observe + fit + candidates), 40x40: {t_gpis:.3f} s  (target <= 1 s)")

    s = problem.sampler(0)
    s.pull(np.arange(1000), np.zeros(1000, np.int64))
    n_shapes = 256
    s.brute_force(n_shapes)  # fills the shape cache for the kernel-only figure
    arms = np.repeat(np.arange(1000), n_shapes)
    pulls = np.tile(np.arange(n_shapes), 1000)
    out = np.empty(arms.size, np.uint8)
    grids, _ = s.live_grids()

    def kernel():
        evaluate_batch(grids, pulls, arms, pulls, s.kernel, out)

    t_k = best_of(kernel)
    kps = arms.size / t_k
    print(f"contact + force-closure kernel: {kps:,.0f} samples/s  (target >= 500,000)")

    def whole(n):
        fresh = problem.sampler(1)
        fresh.brute_force(n)

    t_w = best_of(lambda: whole(200))
    wps = 1000 * 200 / t_w
    print(f"whole sampler, K=1000, CRN, shape sampling included: {wps:,.0f} samples/s  "
          f"(target >= 200,000)")
    t_bf = best_of(lambda: whole(100))
    print(f"brute force 1000 arms x 100 samples (fresh sampler): {t_bf:.3f} s  (target <= 1 s)")

    ind = problem.sampler(2, crn=False)
    t_i = best_of(lambda: ind.brute_force(5), repeat=2)
    print(f"independent sampling (a shape per sample): {1000 * 5 / t_i:,.0f} samples/s")
    k_up, w_up = kps * PAPER_S_PER_SAMPLE, wps * PAPER_S_PER_SAMPLE
    print(f"paper (MATLAB): {1 / PAPER_S_PER_SAMPLE:.0f} samples/s -> speed-up "
          f"kernel x{k_up:,.0f}, whole sampler x{w_up:,.0f}")


if __name__ == "__main__":
    main()
