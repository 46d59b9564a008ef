"""Benchmarks of the distributed planner (prints figures; not a test).

Sections (``--only`` picks some):

``startup``     Ray start-up (in-process local instance) and actor start-up.
``brute``       Brute force, 1000 arms x 1000 samples: serial sampler, pool with
                1 and 2 workers; per-sample cost in the pool vs the serial sampler.
``plan20k``     A sampling-bound plan over 20,000 candidate grasps (iterative
                pruning, a 20,000-pull sweep per round) with 1 and 2 workers,
                and split Thompson (decision-bound) vs serial Thompson.
``split20k``    The split scheme over 20,000 grasps, 20,000-pull rounds: 1 vs 2
                subsets (each samples its own arms).
``overhead``    Coordinator overhead per round, batch M=8 and split M=2, and
                their wall time against the serial planner.
``efficiency``  Pulls to reach 3% of the best grasp (pulls_to_within against a
                brute-force truth): serial Thompson vs split M=2 vs batch M=8.
``cluster``     A simulated 4-node cluster (ray.cluster_utils.Cluster).

Ray start-up is reported on its own and never included in a wall time; so is
actor start-up (plans reuse warm actors, see WarmActors). The machine is shared,
so the load average is printed next to timings.

Usage::

    python experiments/bench_distributed.py [--quick] [--only brute,plan20k]
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

SECTIONS = ("startup", "brute", "plan20k", "split20k", "overhead", "efficiency", "cluster")


def load() -> str:
    a, b, _ = os.getloadavg()
    return f"load {a:.1f}/{b:.1f}"


_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_snapshot() -> dict | None:
    """CPU seconds used so far, by role, from /proc (Linux; None elsewhere).

    Counts this process and its descendants only (the in-process Ray instance:
    its raylet, GCS and workers are started below the driver), so other Ray
    instances on a shared machine are left out. Roles: ``driver`` (this
    process, all threads), the Ray actors by class (``ray::SampleWorker`` ...),
    ``ray daemons`` (every other descendant), and for the whole machine
    ``busy``, ``idle`` and ``steal`` (time the hypervisor gave our vCPUs to
    someone else).
    """
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return None
    out = {"busy": (v[0] + v[1] + v[2] + v[5] + v[6]) / _TICK, "idle": (v[3] + v[4]) / _TICK,
           "steal": v[7] / _TICK}
    procs = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                st = f.read()
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = st[st.rindex(")") + 2:].split()
        procs[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / _TICK, cmd)
    me = os.getpid()
    for pid, (_, t, cmd) in procs.items():
        up, hops = pid, 0
        while up not in (me, 0, 1) and up in procs and hops < 64:
            up, hops = procs[up][0], hops + 1
        if up != me:
            continue
        role = ("driver" if pid == me else cmd.split()[0] if cmd.startswith("ray::")
                else "ray daemons")
        out[role] = out.get(role, 0.0) + t
    return out


def cpu_delta(a: dict | None, b: dict | None) -> dict:
    """``b - a`` by role (a process that exited in between is left out)."""
    if a is None or b is None:
        return {}
    return {k: b[k] - a.get(k, 0.0) for k in b}


def cpu_report(d: dict, rounds: int) -> str:
    """One line: where the CPU went, per round, and the speed-up it allows."""
    worker = d.get("ray::SampleWorker", 0.0)
    if not d or worker <= 0:
        return "(no /proc, or no worker CPU seen: CPU accounting skipped)"
    over = sum(v for k, v in d.items() if k in ("driver", "ray daemons")
               or (k.startswith("ray::") and k != "ray::SampleWorker"))
    cap = d["busy"] + d["idle"] + d["steal"]
    ms = 1e3 / max(1, rounds)
    parts = ", ".join(f"{k.removeprefix('ray::')} {v * ms:.1f}" for k, v in sorted(d.items())
                      if k not in ("busy", "idle", "steal") and v * ms >= 0.05)
    return (f"vCPUs busy {d['busy'] / cap:.0%}, stolen by the host {d['steal'] / cap:.0%}; "
            f"CPU ms a round: {parts}; overhead / sampling {over / worker:.2f} -> "
            f"2 workers can be at most {2.0 / (1.0 + over / worker):.2f}x one on 2 vCPUs")


def best_of(n: int, fn):
    """Run ``fn`` ``n`` times; the result with the smallest ``wall``."""
    out = [fn() for _ in range(n)]
    return min(out, key=lambda r: r[0])


def section(title: str) -> None:
    print(f"\n== {title} ==", flush=True)


def bench_startup(ctx: dict) -> None:
    import ray

    from mabgrasp.distributed import WarmActors, connect

    section("Ray and actor start-up")
    t0 = time.perf_counter()
    session = connect(num_cpus=2)
    print(f"ray start-up (local, in-process, 2 CPUs): {session.startup_s:.2f} s  [{load()}]")
    ctx["session"] = session
    warm = WarmActors()
    t0 = time.perf_counter()
    ray.get([w.ping.remote() for w in warm.workers_for(2)])
    t1 = time.perf_counter()
    print(f"actor start-up: 2 workers (sample workers and subset hosts) {t1 - t0:.2f} s "
          f"(paid once; later plans reuse them)")
    ctx["warm"] = warm


def bench_brute(ctx: dict, quick: bool) -> None:
    from mabgrasp.distributed import brute_force_distributed
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    section("Brute force, 1000 arms x 1000 samples (fish)")
    n = 400 if quick else 1000
    problem = build_problem(builtin_shape("fish"), n_grasps=1000, seed=0)
    brute_force_distributed(problem, 64, workers=2, seed=0, actors=ctx["warm"])  # kernels
    t0 = time.perf_counter()
    serial = problem.sampler(0).brute_force(n)
    t_serial = time.perf_counter() - t0
    us_serial = 1e6 * t_serial / (1000 * n)
    print(f"serial sampler: {t_serial:.2f} s ({us_serial:.2f} us/sample)  [{load()}]")
    walls = {}
    for w in (1, 2):
        def run(w=w):
            bf = brute_force_distributed(problem, n, workers=w, seed=0, actors=ctx["warm"])
            return bf.extra["wall_s"], bf
        wall, bf = best_of(2, run)
        x = bf.extra
        us = 1e6 * sum(x["worker_compute_s"]) / x["samples"]
        same = np.array_equal(bf.p_f, serial.p_f)
        walls[w] = wall
        print(f"pool, {w} worker(s): {wall:.2f} s, {x['batches']} batches of "
              f"~{x['samples'] // x['batches']} samples, {us:.2f} us/sample in the pool "
              f"({us / us_serial:.2f}x serial), equal to serial: {same}  [{load()}]")
    sp = walls[1] / walls[2]
    print(f"speed-up 2 vs 1 workers: {sp:.2f}x (target >= 1.7x)")
    ctx["summary"]["brute force 2 vs 1 workers"] = f"{sp:.2f}x"
    ctx["summary"]["pool us/sample vs serial"] = f"{us / us_serial:.2f}x"


def _speedup_runs(ctx: dict, label: str, run_one, reps: int = 3) -> float:
    """1 and 2 workers alternately, ``reps`` times; best wall time of each."""
    runs: dict = {1: [], 2: []}
    for _ in range(reps):
        for w in (1, 2):
            a = cpu_snapshot()
            r = run_one(w)
            runs[w].append((r, cpu_delta(a, cpu_snapshot())))
    res = {}
    for w in (1, 2):
        r, cpu = min(runs[w], key=lambda x: x[0].wall_s)
        wall = r.wall_s
        res[w] = r
        x = r.extra
        print(f"{label}, {w} worker(s): {wall:.2f} s, {x['rounds']} rounds, "
              f"{r.pulls / wall:,.0f} pulls/s, {1e6 * r.sampling_s / r.pulls:.2f} us "
              f"of worker time a sample, coordinator "
              f"{x['coordinator_overhead_ms_per_round']:.2f} ms/round, best arm {r.best_arm} "
              f"p_f {r.p_f:.3f}  [{load()}]")
        print(f"    {cpu_report(cpu, x['rounds'])}")
    sp = res[1].wall_s / res[2].wall_s
    cpu1 = min(runs[1], key=lambda x: x[0].wall_s)[1]
    cpu2 = min(runs[2], key=lambda x: x[0].wall_s)[1]
    if cpu1.get("ray::SampleWorker", 0) > 0 and cpu2.get("ray::SampleWorker", 0) > 0:
        need = sum(v for k, v in cpu2.items() if k not in ("busy", "idle", "steal"))
        grow = cpu2["ray::SampleWorker"] / cpu1["ray::SampleWorker"]
        print(f"    2 workers: sampling took {grow:.2f}x "
              f"the CPU of 1 worker for the same samples; the plan needed {need:.2f} CPU-s, "
              f"so >= {need / 2:.2f} s on 2 vCPUs, i.e. at most "
              f"{res[1].wall_s / (need / 2):.2f}x the 1-worker wall time")
    same = res[1].best_arm == res[2].best_arm and res[1].p_f == res[2].p_f
    print(f"speed-up 2 vs 1 workers: {sp:.2f}x (target >= 1.7x); same answer: {same}")
    return sp


def bench_plan20k(ctx: dict, quick: bool) -> None:
    from mabgrasp.bandits.policies import IterativePruning, UniformAllocation
    from mabgrasp.distributed import plan_distributed
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape
    from mabgrasp.planning.planner import Planner, build_stopping

    k = 20_000
    warm = ctx["warm"]
    section(f"Plans over {k} candidate grasps (fish)")
    t0 = time.perf_counter()
    problem = build_problem(builtin_shape("fish"), n_grasps=k, seed=0)
    print(f"problem built in {time.perf_counter() - t0:.1f} s")

    # (a) Common random numbers (2 us a sample), 20,000-pull rounds (30 of them, so
    # the per-plan set-up is a small part): iterative pruning, one sweep per round
    # with 10% of the survivors dropped after each (rounds strictly in sequence),
    # and uniform allocation (rounds may overlap).
    budget = 200_000 if quick else 600_000
    for name in ("pruning", "uniform"):
        def make(name=name):
            return IterativePruning(period=k) if name == "pruning" else UniformAllocation()

        print(f"-- (a) CRN sampler, {name}, {k} pulls per round, {budget} pulls")
        r0 = Planner(problem.sampler(0), make(), build_stopping(budget), seed=0).run()
        print(f"serial planner: {r0.wall_s:.2f} s (sampling {r0.sampling_s:.2f} s)  [{load()}]")
        plan_distributed(problem, make(), scheme="batch", workers=2, arms_per_round=k,
                         max_pulls=2 * k, actors=warm)  # warm the caches
        sp_a = _speedup_runs(ctx, "batch", lambda w, make=make: plan_distributed(
            problem, make(), scheme="batch", workers=w, arms_per_round=k,
            max_pulls=budget, seed=0, actors=warm))
        ctx["summary"][f"20k-grasp plan, CRN, {name}, 2 vs 1 workers"] = f"{sp_a:.2f}x"

    # (b) Independent shape samples per pull (--independent, ~200 us a sample).
    m, budget_b = 2000, (8000 if quick else 16_000)
    print(f"-- (b) independent sampling, pruning (period {m}), {m} pulls per round, "
          f"{budget_b} pulls")
    plan_distributed(problem, IterativePruning(period=m), scheme="batch", workers=2,
                     arms_per_round=m, max_pulls=m, crn=False, actors=warm)
    sp_b = _speedup_runs(ctx, "batch", lambda w: plan_distributed(
        problem, IterativePruning(period=m), scheme="batch", workers=w, arms_per_round=m,
        max_pulls=budget_b, seed=0, crn=False, actors=warm))
    ctx["summary"]["20k-grasp plan, independent, 2 vs 1 workers"] = f"{sp_b:.2f}x"

    if quick:
        return
    # (c) Decision-bound contrast: Thompson over 20,000 arms.
    t_budget = 20_000
    rs = Planner(problem.sampler(0), "thompson", build_stopping(t_budget), seed=0).run()
    print(f"-- (c) Thompson, {t_budget} pulls (decision-bound): serial {rs.wall_s:.2f} s  "
          f"[{load()}]")
    r = plan_distributed(problem, "thompson", scheme="split", arms_per_round=2,
                         max_pulls=t_budget, seed=0, actors=warm)
    print(f"split M=2, 2 workers: {r.wall_s:.2f} s ({rs.wall_s / r.wall_s:.2f}x serial; "
          f"each subset draws over 10,000 arms, not 20,000)  [{load()}]")


def bench_split20k(ctx: dict, quick: bool) -> None:
    """The split scheme with 20,000-pull rounds: each subset samples its own
    arms, so two subsets split the sampling. No contest, so that one subset and
    two make exactly the same samples."""
    from mabgrasp.bandits.policies import UniformAllocation
    from mabgrasp.distributed import plan_distributed
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    k = 20_000
    warm = ctx["warm"]
    budget = 200_000 if quick else 600_000
    section(f"Split scheme over {k} candidate grasps (fish)")
    problem = build_problem(builtin_shape("fish"), n_grasps=k, seed=0)
    plan_distributed(problem, UniformAllocation(), scheme="split", arms_per_round=2,
                     max_pulls=2 * k, round_pulls=k, contest_fraction=0.0, actors=warm)
    print(f"-- split scheme, CRN sampler, uniform, {k} pulls per round, {budget} pulls")
    walls: dict = {1: [], 2: []}
    for _ in range(3):
        for m_s in (1, 2):
            c0 = cpu_snapshot()
            r = plan_distributed(problem, UniformAllocation(), scheme="split",
                                 arms_per_round=m_s, max_pulls=budget, round_pulls=k,
                                 contest_fraction=0.0, seed=0, actors=warm)
            cpu = cpu_delta(c0, cpu_snapshot())
            walls[m_s].append(r.wall_s)
            # CPU seconds of the plan (set-up included) by role, from /proc.
            ours = {key: v for key, v in cpu.items() if key not in ("busy", "idle", "steal")}
            subs = ours.get("ray::SubsetActor", 0.0)
            print(f"split, {m_s} subset(s): {r.wall_s:.2f} s, {r.extra['rounds']} rounds, "
                  f"{1e6 * r.sampling_s / r.pulls:.2f} us of subset time a sample; CPU s: "
                  f"subsets {subs:.2f}, everything else {sum(ours.values()) - subs:.2f}  "
                  f"[{load()}]")
            if m_s == 2 and ours:
                # Two subsets keep both vCPUs busy, so the wall time cannot be
                # below all the plan's CPU over two; one subset's wall against that:
                bound = walls[1][-1] / (sum(ours.values()) / 2)
                print(f"   bound on 2 vs 1 subsets on 2 vCPUs from this pair: {bound:.2f}x")
    sp_d = min(walls[1]) / min(walls[2])
    print(f"speed-up 2 vs 1 subsets (best of 3 each): {sp_d:.2f}x (target >= 1.6x)")
    ctx["summary"]["20k-grasp split plan, CRN, 2 vs 1 subsets"] = f"{sp_d:.2f}x"


def bench_overhead(ctx: dict, quick: bool) -> None:
    from mabgrasp.distributed import plan_distributed
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape
    from mabgrasp.planning.planner import Planner, build_stopping

    budget = 5000 if quick else 10_000
    section(f"Coordinator overhead (fish, K=1000, Thompson, {budget} pulls, 2 workers)")
    problem = build_problem(builtin_shape("fish"), n_grasps=1000, seed=0)
    plan_distributed(problem, "thompson", scheme="split", arms_per_round=2, max_pulls=budget,
                     seed=1, actors=ctx["warm"])  # warm the subsets' caches and kernels
    # Serial and split alternate, best of 3 each: on a shared machine one
    # measurement of either can be off by 2x, and the ratio of two single
    # measurements with it.
    serial, split = [], []
    for _ in range(3):
        serial.append(Planner(problem.sampler(0), "thompson", build_stopping(budget),
                              seed=0).run())
        split.append(plan_distributed(problem, "thompson", scheme="split", workers=2,
                                      arms_per_round=2, max_pulls=budget, seed=0,
                                      actors=ctx["warm"]))
    r0 = min(serial, key=lambda r: r.wall_s)
    print(f"serial: {r0.wall_s:.2f} s ({budget / r0.wall_s:,.0f} pulls/s; best of 3: "
          f"{', '.join(f'{r.wall_s:.2f}' for r in serial)})  [{load()}]")
    worst = 0.0
    batch = plan_distributed(problem, "thompson", scheme="batch", workers=2, arms_per_round=8,
                             max_pulls=budget, seed=0, actors=ctx["warm"])
    for scheme, m, r in (("batch", 8, batch),
                         ("split", 2, min(split, key=lambda r: r.wall_s))):
        x = r.extra
        over = x["coordinator_overhead_ms_per_round"]
        worst = max(worst, over)
        tries = "" if scheme == "batch" else (
            f" (best of 3: {', '.join(f'{q.wall_s:.2f}' for q in split)})")
        print(f"{scheme} M={m}: {r.wall_s:.2f} s{tries} ({budget / r.wall_s:,.0f} pulls/s), "
              f"{x['rounds']} rounds ({1e3 * r.wall_s / x['rounds']:.2f} ms each), "
              f"{x['syncs']} syncs; coordinator: {over:.3f} ms/round seen by the driver, "
              f"{x['coordinator_busy_ms_per_sync']:.3f} ms/sync inside it; "
              f"{r.wall_s / r0.wall_s:.2f}x the serial wall time  [{load()}]")
        if scheme == "split":
            ctx["summary"]["split M=2, K=1000, wall vs serial"] = f"{r.wall_s / r0.wall_s:.2f}x"
    ctx["summary"]["coordinator overhead ms/round (worst)"] = f"{worst:.3f}"


def bench_efficiency(ctx: dict, quick: bool) -> None:
    from mabgrasp.distributed import brute_force_distributed, plan_distributed
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape
    from mabgrasp.planning.planner import Planner, build_stopping, pulls_to_within

    shapes = ("fish", "box") if quick else ("fish", "box", "ell", "cross")
    seeds = range(3) if quick else range(5)
    k, budget = 100, 10_000
    section(f"Sample efficiency: pulls to reach 3% of the best grasp (K={k}, budget {budget})")
    ratios = {"split M=2": [], "batch M=8": []}
    for name in shapes:
        problem = build_problem(builtin_shape(name), n_grasps=k, seed=0)
        # Truth from pull indices the plans never reach.
        truth = brute_force_distributed(problem, 2000, workers=2, seed=0, start=100_000,
                                        actors=ctx["warm"]).p_f
        rows = {"serial": [], "split M=2": [], "batch M=8": []}
        for seed in seeds:
            r = Planner(problem.sampler(seed), "thompson", build_stopping(budget),
                        seed=seed).run()
            rows["serial"].append(pulls_to_within(r.trace["pulls"], r.trace["best"], truth))
            for label, scheme, m in (("split M=2", "split", 2), ("batch M=8", "batch", 8)):
                r = plan_distributed(problem, "thompson", scheme=scheme, workers=2,
                                     arms_per_round=m, max_pulls=budget, seed=seed,
                                     actors=ctx["warm"])
                rows[label].append(pulls_to_within(r.trace["pulls"], r.trace["best"], truth))
        med = {key: float(np.median(v)) for key, v in rows.items()}
        line = ", ".join(
            f"{key} median {med[key]:.0f} {[int(x) if math.isfinite(x) else x for x in v]}"
            for key, v in rows.items())
        print(f"{name}: {line}")
        for label in ratios:
            if math.isfinite(med[label]) and math.isfinite(med["serial"]) and med["serial"] > 0:
                ratios[label].append(med[label] / med["serial"])
    for label, v in ratios.items():
        if v:
            print(f"{label} / serial, per-shape median ratios {np.round(v, 2).tolist()}, "
                  f"geometric mean {math.exp(np.mean(np.log(v))):.2f}x (target <= 1.3x)")
            ctx["summary"][f"pulls to 3%: {label} / serial"] = \
                f"{math.exp(np.mean(np.log(v))):.2f}x"


def bench_cluster(ctx: dict, quick: bool) -> None:
    import ray
    from ray.cluster_utils import Cluster

    from mabgrasp.distributed import WarmActors, brute_force_distributed, plan_distributed
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    section("Simulated 4-node cluster (head + 3 nodes, 1 CPU each, on this 2-core machine)")
    if "warm" in ctx:
        ctx.pop("warm").close()
    if "session" in ctx:
        ctx.pop("session").shutdown()
    t0 = time.perf_counter()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1,
                                                            "include_dashboard": False})
    try:
        for _ in range(3):
            cluster.add_node(num_cpus=1)
        ray.init(address=cluster.address, log_to_driver=False)
        cluster.wait_for_nodes()
        print(f"cluster start-up: {time.perf_counter() - t0:.1f} s; "
              f"{len(ray.nodes())} nodes, {ray.cluster_resources()['CPU']:g} CPUs")
        problem = build_problem(builtin_shape("fish"), n_grasps=1000, seed=0)
        with WarmActors() as warm:
            n = 200 if quick else 500
            for w in (2, 4):
                brute_force_distributed(problem, 32, workers=w, seed=0, actors=warm)
                bf = brute_force_distributed(problem, n, workers=w, seed=0, actors=warm)
                x = bf.extra
                print(f"brute force {1000 * n} samples, {w} workers: {x['wall_s']:.2f} s, "
                      f"{x['samples'] / x['wall_s']:,.0f} samples/s  [{load()}]")
            budget = 10_000
            for scheme, m in (("batch", 8), ("split", 2)):
                seen = {}

                def where(plan, r, seen=seen):
                    if r == 1:
                        seen.update(plan.actor_nodes())

                r = plan_distributed(problem, "thompson", scheme=scheme, workers=4,
                                     arms_per_round=m, max_pulls=budget, seed=0,
                                     actors=warm, on_round=where)
                nodes = {*seen.get("workers", []), *seen.get("subsets", []),
                         seen.get("coordinator")}
                print(f"{scheme} M={m}, 4 workers: {r.wall_s:.2f} s, "
                      f"{budget / r.wall_s:,.0f} pulls/s, actors on {len(nodes)} nodes, "
                      f"best arm {r.best_arm}  [{load()}]")
    finally:
        ray.shutdown()
        cluster.shutdown()


def main() -> None:
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes")
    ap.add_argument("--only", default=",".join(SECTIONS),
                    help=f"comma-separated sections of {', '.join(SECTIONS)}")
    args = ap.parse_args()
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in SECTIONS]
    if bad:
        ap.error(f"unknown sections {bad}")
    print(f"machine: {os.cpu_count()} cores, {load()}")
    ctx: dict = {"summary": {}}
    try:
        if any(s != "cluster" for s in only):
            bench_startup(ctx)
        for name in only:
            if name == "startup":
                continue
            globals()[f"bench_{name}"](ctx, args.quick)
    finally:
        if "warm" in ctx:
            ctx["warm"].close()
        if "session" in ctx:
            ctx["session"].shutdown()
    section("Summary")
    for key, value in ctx["summary"].items():
        print(f"{key}: {value}")


if __name__ == "__main__":
    main()
