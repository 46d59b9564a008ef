"""The two protocols side by side (prints figures; not a test).

* GPIS build time, ``stated`` vs ``original`` (interleaved, best of 5), on the
  four Kimia-99 shapes of ``../shared/paper-protocol.md``;
* under ``original``, the P_F landscape of each shape from the shared
  1000 x 1000 outcome table, truth (S + 1) / (N + 2): best P_F, grasps within
  3% and 10% of it, and the table's best re-estimated on 4,000 fresh samples
  (the winner's curse), with and without the gradient observations;
* what sampling the SDF jointly with its gradient would cost: a Cholesky of the
  (3 M^2)^2 joint posterior against the M^2 one.

    python experiments/bench_protocols.py
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time

import numpy as np
from paths import KIMIA99
from scipy import linalg

from mabgrasp.config.presets import get_protocol
from mabgrasp.planar.shapes import load_shape

SHAPES = ("trainimage1_1", "trainimage3_2", "trainimage6_5", "trainimage9_3")
FRESH_START = 1 << 40


def landscape(protocol, shape) -> str:
    problem = protocol.build_problem(shape)
    sampler = problem.sampler(protocol.problem.seed, crn=protocol.sampling.crn)
    t0 = time.perf_counter()
    table = sampler.outcome_table(1000).outcomes
    dt = time.perf_counter() - t0
    pf = (table.sum(axis=1) + 1) / (table.shape[1] + 2)
    best = pf.max()
    top = np.argsort(-pf)[:20]
    fresh = sampler.brute_force(4000, arms=top, start=FRESH_START).p_f
    return (f"table {dt:.1f} s, best P_F {best:.3f}, within 3% {(pf >= 0.97 * best).sum()}, "
            f"within 10% {(pf >= 0.9 * best).sum()}, median {np.median(pf):.3f}; on 4,000 "
            f"fresh samples the table's best {fresh[0]:.3f}, the best of its top 20 "
            f"{fresh.max():.3f}")


def main() -> None:
    print(f"machine: {os.cpu_count()} cores, {platform.machine()}, python "
          f"{platform.python_version()}, load {os.getloadavg()[0]:.1f}")
    stated, original = get_protocol("stated"), get_protocol("original")
    no_grad = original.replace(gpis=dataclasses.replace(original.gpis, gradients=False))
    for name in SHAPES:
        shape = load_shape(KIMIA99 / f"{name}.png")
        times = {"stated": [], "original": []}
        for _ in range(5):
            for label, proto in (("stated", stated), ("original", original)):
                t0 = time.perf_counter()
                proto.build_problem(shape)
                times[label].append(time.perf_counter() - t0)
        print(f"{name}: GPIS build " + ", ".join(f"{k} {min(v):.3f} s" for k, v in times.items()),
              flush=True)
        print(f"    original: {landscape(original, shape)}", flush=True)
        print(f"    original without gradient observations: {landscape(no_grad, shape)}",
              flush=True)
    m2 = stated.problem.grid_size ** 2
    rng = np.random.default_rng(0)
    for n in (m2, 3 * m2):
        a = rng.standard_normal((n, n))
        cov = a @ a.T / n + np.eye(n)
        t0 = time.perf_counter()
        linalg.cholesky(cov, lower=True, check_finite=False)
        print(f"Cholesky of a {n} x {n} posterior: {time.perf_counter() - t0:.2f} s, factor "
              f"{n * n * 8 / 2**20:.0f} MiB", flush=True)


if __name__ == "__main__":
    main()
