"""The command-line and dataset parts of ``experiments/bench_mesh.py`` (issue 23).

* :func:`bench_cold_cli`: ``python -m mabgrasp plan MESH --json`` in a fresh
  process, first with an empty numba cache (a fresh ``NUMBA_CACHE_DIR``: it
  compiles everything), then again on the cache it wrote (warm), in one run;
  wall and CPU (the process and its children) each.
* :func:`bench_compile`: the same cold plan with a listener on numba's
  ``numba:compile`` event: CPU seconds per compiled function, exclusive of the
  functions it compiled in turn.
* :func:`bench_dataset`: the 26 OCRTOC meshes as a dataset (``plan_many``) on a
  local Ray with 1 worker, then 2 (every worker process warmed first):
  objects/s, the ratio (target 2 workers >= 1.8x), the driver's RSS.

Imported by ``bench_mesh.py`` (beside it; experiments/ is not a package).
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OCRTOC = ROOT.parent / "shared" / "data" / "meshes" / "ocrtoc"

#: Run in the child of :func:`bench_compile`: the plan with a compile listener.
_PROFILE = r"""
import sys, time
from numba.core import event
stack, rec = [], {}
class L(event.Listener):
    def on_start(self, ev):
        stack.append((ev.data["dispatcher"], time.process_time(), [0.0]))
    def on_end(self, ev):
        d, t0, child = stack.pop()
        dt = time.process_time() - t0
        key = f"{d.py_func.__module__}.{d.py_func.__qualname__}"
        r = rec.setdefault(key, [0, 0.0])
        r[0] += 1
        r[1] += dt - child[0]
        if stack:
            stack[-1][2][0] += dt
cm = event.install_listener("numba:compile", L())
cm.__enter__()
from mabgrasp.cli.main import main
rc = main(sys.argv[1:])
for k, (n, s) in rec.items():
    print(f"COMPILE {s:.3f} {n} {k}", file=sys.stderr)
print(f"CPU {time.process_time():.3f}", file=sys.stderr)
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if "PYTHONPATH" in env else "")
    env.update(extra)
    return env


def loadavg() -> str:
    return " / ".join(Path("/proc/loadavg").read_text().split()[:3])


def _run(argv: list[str], env: dict[str, str]) -> tuple[float, float, subprocess.CompletedProcess]:
    """Wall seconds, CPU seconds of the child and its children, the outcome."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w = time.perf_counter()
    out = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=str(ROOT))
    wall = time.perf_counter() - w
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall, cpu, out


def _plan_args(mesh: Path, grasps: int, pulls: int) -> list[str]:
    """``plan`` and its arguments for one quiet JSON plan of ``mesh``."""
    return [
        "plan",
        str(mesh),
        "--grasps",
        str(grasps),
        "--max-pulls",
        str(pulls),
        "--json",
        "--no-progress",
    ]


def bench_cold_cli(mesh: Path, grasps: int = 1000, pulls: int = 10_000) -> None:
    """Cold and warm, of one CLI plan."""
    argv = [sys.executable, "-m", "mabgrasp", *_plan_args(mesh, grasps, pulls)]
    print(
        f"mabgrasp plan {mesh.name} ({grasps} grasps, {pulls:,} pulls), each in a fresh "
        f"process (CPU: the process and its children):"
    )
    cold_dir = tempfile.mkdtemp(prefix="numba-cold-")
    runs = [
        ("cold (empty numba cache)", _env(NUMBA_CACHE_DIR=cold_dir)),
        ("warm (the cache the cold run wrote)", _env(NUMBA_CACHE_DIR=cold_dir)),
    ]
    for label, env in runs:
        load = loadavg()
        wall, cpu, out = _run(argv, env)
        if out.returncode:
            print(f"  {label}: failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        notice = "with" if "compiling numba kernels" in out.stderr else "without"
        target = "  (target <= 30 s)" if label.startswith("cold (") else ""
        print(
            f"  {label}: {wall:.1f} s wall, {cpu:.1f} s CPU, {notice} the compile notice; "
            f"load average before {load}{target}"
        )


def bench_compile(mesh: Path, grasps: int = 1000, pulls: int = 10_000, top: int = 25) -> None:
    """Per-function compile CPU of a cold CLI plan, everything in one process."""
    env = _env(NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="numba-cold-"))
    argv = [sys.executable, "-c", _PROFILE, *_plan_args(mesh, grasps, pulls)]
    load = loadavg()
    wall, _, out = _run(argv, env)
    rows, cpu = [], float("nan")
    for ln in out.stderr.splitlines():
        if ln.startswith("COMPILE "):
            _, s, n, name = ln.split(maxsplit=3)
            rows.append((float(s), int(n), name))
        elif ln.startswith("CPU "):
            cpu = float(ln.split()[1])
    rows.sort(reverse=True)
    total = sum(r[0] for r in rows)
    by_module: dict[str, float] = {}
    for s, _, name in rows:
        parts = name.split(".")
        mod = ".".join(parts[:3] if name.startswith("mabgrasp") else parts[:2])
        by_module[mod] = by_module.get(mod, 0.0) + s
    print(
        f"cold plan of {mesh.name}, one process: {wall:.1f} s wall, "
        f"{cpu:.1f} s CPU, of which numba compiles {total:.1f} s CPU in {len(rows)} "
        f"functions (load average before {load}); by module:"
    )
    for mod, s in sorted(by_module.items(), key=lambda kv: -kv[1]):
        print(f"  {s:6.2f} s  {mod}")
    print(f"the {top} costliest functions (CPU s, exclusive of their callees' compiles):")
    for s, n, name in rows[:top]:
        print(f"  {s:6.2f} s  {name}" + (f"  ({n} signatures)" if n > 1 else ""))


def bench_dataset(grasps: int = 1000, pulls: int = 10_000, folder: Path = OCRTOC) -> None:
    """The OCRTOC meshes as a dataset on a local Ray, 1 worker then 2."""
    os.environ["PYTHONPATH"] = _env()["PYTHONPATH"]  # Ray's workers: this checkout
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import psutil
    import ray

    from mabgrasp.dataset.run import plan_many
    from mabgrasp.dataset.tasks import PlanConfig, expand_paths, make_task, plan_object
    from mabgrasp.distributed.tasks import TaskRunner

    cfg = PlanConfig(n_grasps=grasps, max_pulls=pulls, seed=0)
    paths = expand_paths(folder)
    print(
        f"dataset: the {len(paths)} meshes of {folder.name}, K={grasps}, {pulls:,} pulls "
        f"each, {os.cpu_count()} CPUs, load average {loadavg()}"
    )
    plan_object(make_task(0, paths[0], cfg))  # numba's cache written and loaded here
    me = psutil.Process()
    rss0 = me.memory_info().rss
    runner = TaskRunner(workers=None, num_cpus=2).start()
    print(
        f"  local Ray started in {runner.startup_s:.1f} s; cluster CPUs "
        f"{ray.cluster_resources().get('CPU')}"
    )
    rates = {}
    try:
        # Every worker process warm (imports, numba's cache) before timing.
        list(plan_many(paths[: 2 * runner.workers], cfg, runner=runner))
        for workers in (1, 2):
            runner.workers = workers
            load = loadavg()
            t0 = time.perf_counter()
            outs = list(plan_many(paths, cfg, runner=runner))
            wall = time.perf_counter() - t0
            failed = [o.task.path for o in outs if not o.ok]
            rates[workers] = len(outs) / wall
            per_obj = sum(o.wall_s for o in outs) / len(outs)
            print(
                f"  {workers} worker{'s' if workers > 1 else ' '}: {rates[workers]:.3f} "
                f"objects/s ({wall:.1f} s wall, {per_obj:.2f} s per object in its task, "
                f"{len({o.pid for o in outs})} worker processes, {len(failed)} failed); "
                f"load average before {load}; driver RSS {me.memory_info().rss / 2**20:.0f} "
                f"MiB"
            )
    finally:
        runner.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"  2 workers / 1 worker: {rates[2] / rates[1]:.2f}x (target >= 1.8x); driver RSS "
        f"{rss0 / 2**20:.0f} MiB before Ray, peak {peak:.0f} MiB"
    )
