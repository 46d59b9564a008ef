"""Benchmark and accuracy report for mabgrasp.bandits.gittins (not a test).

Prints, for each discount factor, the wall-clock and CPU time of
``build_table`` (the requirement: gamma = 0.99, alpha + beta <= 1000 within
60 s on two cores), the table's own error figures, and the largest deviation
from the per-state Newton solver (``gittins_index`` with a deeper lattice) on
random states. For gamma = 0.999 it also reports how far the Brezzi–Lai (2002)
approximation, used beyond the exact region, is from the exact index at and
beyond the boundary.

Run: ``python experiments/bench_gittins.py [--quick] [--gammas 0.9 0.99 ...]``.
The machine may be shared: the load average is printed with each timing, and
CPU time / threads is a load-independent view of the work.
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

from mabgrasp.bandits.gittins import (
    brezzi_lai_index,
    build_table,
    default_max_n,
    gittins_index,
)


def _random_states(rng: np.random.Generator, max_n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    n = rng.integers(2, max_n + 1, size=k)
    a = np.floor(rng.random(k) * (n - 1)).astype(int) + 1
    b = n - a
    # Always include the extremes of the deepest diagonal and the prior.
    extra_a = np.array([1, max_n - 1, max_n // 2, 1, 2, 1])
    extra_b = np.array([max_n - 1, 1, max_n - max_n // 2, 1, 1, 2])
    return np.r_[a, extra_a].astype(float), np.r_[b, extra_b].astype(float)


def bench_one(gamma: float, max_n: int, n_check: int, rng: np.random.Generator) -> None:
    load = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    tab = build_table(gamma, max_n)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(
        f"gamma={gamma:<6} max_n={max_n:<5} H={tab.horizon:<5} rates={tab.n_lambda:<6} "
        f"build {wall:6.1f} s wall, {cpu:6.1f} s CPU (load {load:.1f}) | "
        f"error_bound {tab.error_bound:.1e}  error_estimate {tab.error_estimate:.1e}",
        flush=True,
    )
    a, b = _random_states(rng, max_n, n_check)
    t0 = time.perf_counter()
    ref = gittins_index(a, b, gamma, tol=1e-8)
    dt = time.perf_counter() - t0
    dev = np.abs(tab.index(a, b) - ref)
    j = int(np.argmax(dev))
    print(
        f"    vs gittins_index(tol=1e-8) on {a.size} states ({dt:.1f} s): "
        f"max |diff| {dev.max():.1e} at ({a[j]:.0f}, {b[j]:.0f}), mean {dev.mean():.1e}",
        flush=True,
    )
    if gamma == 0.99 and max_n >= 1000:
        verdict = "OK" if wall <= 60 else "TOO SLOW"
        print(f"    requirement gamma=0.99, max_n=1000 within 60 s: {verdict}", flush=True)
    if max_n < 1000:
        _boundary_report(tab, rng)


def _boundary_report(tab, rng: np.random.Generator) -> None:
    n0 = tab.max_n
    a = np.arange(1, n0, dtype=float)
    b = n0 - a
    dev = np.abs(brezzi_lai_index(a, b, tab.gamma) - tab.table[a.astype(int), b.astype(int)])
    j = int(np.argmax(dev))
    print(
        f"    Brezzi-Lai vs exact on the boundary diagonal n={n0}: max |diff| {dev.max():.4f} "
        f"at ({a[j]:.0f}, {b[j]:.0f}), mean {dev.mean():.4f}",
        flush=True,
    )
    for n in (n0 + 1, 2 * n0, 1000):
        if n < n0 + 1:
            continue
        aa = np.unique(np.clip(np.round(np.r_[rng.random(6), 0.0, 1.0] * n), 1, n - 1))
        bb = n - aa
        t0 = time.perf_counter()
        exact = gittins_index(aa, bb, tab.gamma)
        dt = time.perf_counter() - t0
        d = np.abs(tab.index(aa, bb) - exact)
        print(
            f"    beyond the table, n={n}: Brezzi-Lai max |diff| {d.max():.4f} over "
            f"{aa.size} states (exact by gittins_index in {dt:.1f} s)",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gammas", type=float, nargs="*", default=[0.9, 0.98, 0.99, 0.999])
    ap.add_argument("--max-n", type=int, default=None, help="default: default_max_n(gamma)")
    ap.add_argument("--check", type=int, default=200, help="random states checked per gamma")
    ap.add_argument("--quick", action="store_true", help="max_n=200, 50 checks")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.quick:
        args.max_n, args.check = 200, 50
    rng = np.random.default_rng(args.seed)

    print(f"cores {os.cpu_count()}, numba threads {numba.get_num_threads()}", flush=True)
    t0 = time.perf_counter()
    build_table(0.9, 10, n_lambda=64)
    gittins_index(1.0, 1.0, 0.9)
    print(f"JIT load/compile: {time.perf_counter() - t0:.1f} s", flush=True)

    t0 = time.perf_counter()
    gittins_index(1.0, 1.0, 0.99)
    t1 = time.perf_counter()
    gittins_index(1.0, 1.0, 0.999)
    t2 = time.perf_counter()
    print(f"gittins_index(1, 1): gamma=0.99 {1e3 * (t1 - t0):.1f} ms, "
          f"gamma=0.999 {1e3 * (t2 - t1):.0f} ms", flush=True)  # fmt: skip

    for gamma in args.gammas:
        max_n = args.max_n if args.max_n is not None else default_max_n(gamma)
        bench_one(gamma, max_n, args.check, rng)


if __name__ == "__main__":
    main()
