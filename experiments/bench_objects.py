"""Benchmark of object-parallel planning (``mabgrasp plan DIR``, ``plan_many``).

    python experiments/bench_objects.py [--parts throughput,cluster,memory,resume]

Prints, each measured in this one run (the machine is shared: loads and CPU
accounting are printed with the figures, treat them as noisy):

* ``throughput``: the 99 Kimia-99 shapes, K = 1000, 10,000 pulls each, planned
  in one plain process, then with Ray and 1 worker, then 2 workers (objects/s;
  target 2 workers >= 1.8x one), and the Ray path's per-object overhead
  against the plain process (target <= 10%).
* ``cluster``: the same plans on a simulated 4-node cluster
  (``ray.cluster_utils.Cluster``: a 0-CPU head and four 1-CPU nodes).
* ``memory``: the driver's peak RSS for 10,000 objects (small built-in shapes
  written as image files, K = 100, 200 pulls, grid 16) against 100 objects
  (target within 1.5x); each driver is its own process (the CLI).
* ``resume``: a CLI run interrupted with SIGINT (Ctrl-C) at ~50% and resumed,
  against an uninterrupted run (total object work, target <= 1.1x; wall time).
* ``raydata`` (not in the default parts: Ray Data needs pandas and pyarrow,
  which mabgrasp does not depend on): the same plans through Ray Data's
  streaming ``map`` instead of tasks (objects/s).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from paths import KIMIA99

ROOT = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def machine_busy() -> tuple[float, float]:
    """(busy CPU-seconds of the whole machine, wall seconds) from /proc/stat."""
    f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = f[3] + f[4]
    return (sum(f[:8]) - idle) / TICK, time.monotonic()


def proc_cpu(pids) -> float:
    """utime + stime of live processes, seconds."""
    total = 0.0
    for pid in pids:
        try:
            raw = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        fields = raw[raw.rfind(")") + 2:].split()
        total += (int(fields[11]) + int(fields[12])) / TICK
    return total


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


class Phase:
    """Wall time, machine CPU busy and (optionally) given processes' CPU over a phase."""

    def __enter__(self):
        self.busy0, self.t0 = machine_busy()
        self.load0 = loadavg()
        return self

    def __exit__(self, *exc):
        self.busy1, self.t1 = machine_busy()
        self.wall = self.t1 - self.t0
        self.busy = self.busy1 - self.busy0

    def line(self, own_cpu: float | None = None) -> str:
        s = (f"wall {self.wall:.1f} s, machine busy {self.busy / self.wall:.2f} of "
             f"{os.cpu_count()} CPUs, load {self.load0}")
        if own_cpu is not None:
            s += (f"; our planners {own_cpu:.1f} CPU-s ({own_cpu / self.wall:.2f} CPUs), "
                  f"others {(self.busy - own_cpu) / self.wall:.2f} CPUs")
        return s


def part_throughput(cluster: bool = False) -> None:
    import ray

    from mabgrasp.dataset.run import plan_many
    from mabgrasp.dataset.tasks import PlanConfig, expand_paths, make_task, plan_object
    from mabgrasp.distributed.tasks import TaskRunner

    cfg = PlanConfig(n_grasps=1000, max_pulls=10_000, seed=0)
    paths = expand_paths(KIMIA99)
    where = "simulated 4-node cluster (0-CPU head, four 1-CPU nodes)" if cluster else "throughput"
    print(f"# {where}: {len(paths)} Kimia-99 shapes, K={cfg.n_grasps}, "
          f"{cfg.max_pulls} pulls each, {os.cpu_count()} CPUs")
    plan_object(make_task(0, paths[0], cfg))  # numba cache loaded in this process
    if not cluster:
        c0 = time.process_time()
        with Phase() as ph:
            t_obj = [plan_object(make_task(i, p, cfg)).wall_s for i, p in enumerate(paths)]
        plain = len(paths) / ph.wall
        print(f"plain process : {plain:.3f} objects/s, {sum(t_obj) / len(paths) * 1000:.0f} ms "
              f"per object; {ph.line(time.process_time() - c0)}")
        runner = TaskRunner(workers=None, num_cpus=2).start()
    else:
        from ray.cluster_utils import Cluster

        c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0,
                                                           "include_dashboard": False})
        for _ in range(4):
            c.add_node(num_cpus=1)
        ray.init(address=c.address, log_to_driver=False)
        c.wait_for_nodes()
        runner = TaskRunner().start()
    print(f"Ray start {runner.startup_s:.1f} s; cluster CPUs "
          f"{ray.cluster_resources().get('CPU')}")
    try:
        # Warm every worker process (imports, numba's cache) before timing.
        warm = list(plan_many(paths[: 2 * runner.workers], cfg, runner=runner))
        pids = {o.pid for o in warm}
        rates = {}
        counts = (runner.workers,) if cluster else (1, 2)
        for workers in counts:
            runner.workers = workers
            cpu0 = proc_cpu(pids)
            with Phase() as ph:
                outs = list(plan_many(paths, cfg, runner=runner))
            if {o.pid for o in outs} - pids:
                print("  (new worker processes during the phase: CPU accounting partial)")
            cpu = proc_cpu(pids) - cpu0
            obj_s = sum(o.wall_s for o in outs) / len(outs)
            rates[workers] = len(outs) / ph.wall
            assert all(o.ok for o in outs)
            nodes = len({o.node for o in outs})
            print(f"Ray, {workers} worker{'s' if workers > 1 else ' '}: {rates[workers]:.3f} "
                  f"objects/s, {obj_s * 1000:.0f} ms per object in its task, {nodes} node(s), "
                  f"{len({o.pid for o in outs})} worker processes; {ph.line(cpu)}")
        if not cluster:
            print(f"2 workers / 1 worker: {rates[2] / rates[1]:.2f}x (target >= 1.8x)")
            print(f"per-object overhead of the Ray path (1 worker vs plain process): "
                  f"{plain / rates[1] - 1:+.1%} (target <= 10%)")
    finally:
        runner.close()
        if cluster:
            ray.shutdown()
            c.shutdown()


def _write_builtin_images(folder: Path, n: int) -> None:
    """``n`` small image files of the built-in shapes, each turned by its own angle."""
    import cv2
    import numpy as np

    from mabgrasp.planar.builtin_shapes import builtin_masks

    masks = [(m() * 255).astype(np.uint8) for m in builtin_masks().values()]
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        m = masks[i % len(masks)]
        c = (m.shape[1] / 2, m.shape[0] / 2)
        rot = cv2.getRotationMatrix2D(c, (i * 0.137) % 360, 0.9)
        img = cv2.warpAffine(m, rot, (m.shape[1], m.shape[0]))
        img = cv2.resize(img, (64, 64), interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(folder / f"obj{i:06d}.png"), img)


_DRIVER = """
import resource, signal, sys, time
from mabgrasp.cli.main import main
# A shell's background job starts with SIGINT ignored; Ctrl-C at a terminal is not.
signal.signal(signal.SIGINT, signal.default_int_handler)
t = time.perf_counter()
rc = main(sys.argv[1:])
print("DRIVER", rc, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
      time.perf_counter() - t, file=sys.stderr)
"""


def _drive(args: list[str], **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _DRIVER, *map(str, args)], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


def _driver_line(err: str) -> tuple[int, int, float]:
    for ln in err.splitlines():
        if ln.startswith("DRIVER "):
            _, rc, rss, wall = ln.split()
            return int(rc), int(rss), float(wall)
    raise RuntimeError(f"no DRIVER line: {err[-2000:]}")


def part_memory(big: int = 10_000) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-objects-") as tmp:
        tmp = Path(tmp)
        sizes = (100, big)
        print(f"# memory: driver peak RSS, built-in shapes (64x64 images), K=100, 200 pulls, "
              f"grid 16, load {loadavg()}")
        rss = {}
        for n in sizes:
            folder = tmp / f"d{n}"
            _write_builtin_images(folder, n)
            out = tmp / f"r{n}.jsonl"
            p = _drive(["plan", folder, "--grasps", 100, "--max-pulls", 200, "--grid", 16,
                        "--out", out, "--no-progress"])
            _, err = p.communicate()
            rc, rss[n], wall = _driver_line(err)
            lines = out.read_bytes().count(b"\n")
            print(f"{n:6d} objects: peak RSS {rss[n] / 1024:.0f} MiB, {lines} lines, "
                  f"{wall:.0f} s ({n / wall:.1f} objects/s), exit {rc}")
            if rc:
                from mabgrasp.dataset.store import summarize

                for path, etype, msg in summarize(out).failures[:5]:
                    print(f"  failed: {Path(path).name}: {etype}: {msg}")
        print(f"{big} vs 100 objects: {rss[big] / rss[100]:.2f}x (target <= 1.5x)")


def part_resume() -> None:
    with tempfile.TemporaryDirectory(prefix="bench-resume-") as tmp:
        tmp = Path(tmp)
        args = ["plan", KIMIA99, "--grasps", 500, "--max-pulls", 5000, "--no-progress",
                "--workers", 2]
        print(f"# resume: 99 Kimia shapes, K=500, 5000 pulls, 2 workers, load {loadavg()}")
        full = tmp / "full.jsonl"
        p = _drive([*args, "--out", full])
        _, err = p.communicate()
        _, _, t_full = _driver_line(err)
        work_full = sum(json.loads(ln)["wall_s"] for ln in full.read_text().splitlines())
        part = tmp / "part.jsonl"
        p = _drive([*args, "--out", part], start_new_session=True)
        while not part.exists() or part.read_bytes().count(b"\n") < 50:
            time.sleep(0.05)
        os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C sends: the whole process group
        _, err = p.communicate()
        rc1, _, t1 = _driver_line(err)
        n1 = part.read_bytes().count(b"\n")
        p = _drive([*args, "--out", part])
        _, err = p.communicate()
        rc2, _, t2 = _driver_line(err)
        recs = [json.loads(ln) for ln in part.read_text().splitlines()]
        work = sum(r["wall_s"] for r in recs)
        assert len({r["path"] for r in recs}) == len(recs) == 99
        print(f"uninterrupted: {t_full:.1f} s wall, {work_full:.1f} s object work")
        print(f"interrupted at {n1}/99 (exit {rc1}) after {t1:.1f} s, resumed (exit {rc2}) in "
              f"{t2:.1f} s: {len(recs)} lines, one per object")
        # Objects planned: those in the file once each, plus at most the 2 that were in
        # flight at the interrupt (their work is lost, their lines never written).
        print(f"objects planned: at most {len(recs) + 2} for 99 = {(len(recs) + 2) / 99:.2f}x "
              f"(target <= 1.1x)")
        print(f"total wall {t1 + t2:.1f} s = {(t1 + t2) / t_full:.2f}x; object work in the store "
              f"{work:.1f} s = {work / work_full:.2f}x")
        cold = _cold_start(recs[:n1]) + _cold_start(recs[n1:])
        print(f"of which the resumed run's fresh workers: {_cold_start(recs[n1:]):.1f} s of "
              f"first-object warm-up (imports, numba cache) against "
              f"{_cold_start(_lines(full)):.1f} s in the uninterrupted run ({cold:.1f} s in the "
              f"two halves), plus a second Ray start")


def _lines(path: Path) -> list[dict]:
    return [json.loads(ln) for ln in path.read_text().splitlines()]


def _cold_start(recs: list[dict]) -> float:
    """Seconds the first object of each worker process took beyond the median object."""
    import statistics

    if not recs:
        return 0.0
    med = statistics.median(r["wall_s"] for r in recs)
    first: dict = {}
    for r in recs:
        first.setdefault(r["pid"], r["wall_s"])
    return sum(max(0.0, w - med) for w in first.values())


def _ray_data_plan(row: dict) -> dict:
    from mabgrasp.dataset.tasks import PlanConfig, make_task, plan_object

    cfg = PlanConfig(**json.loads(row["cfg"]))
    out = plan_object(make_task(0, row["path"], cfg))
    return {"path": row["path"], "p_f": out.result["p_f"] if out.ok else -1.0}


def part_raydata() -> None:
    import ray
    import ray.data

    from mabgrasp.dataset.run import plan_many
    from mabgrasp.dataset.tasks import PlanConfig, expand_paths
    from mabgrasp.distributed.tasks import TaskRunner

    cfg = PlanConfig(n_grasps=500, max_pulls=5000, seed=0)
    paths = expand_paths(KIMIA99)
    print(f"# tasks vs Ray Data: 99 Kimia shapes, K=500, 5000 pulls, 2 workers, "
          f"load {loadavg()}")
    runner = TaskRunner(num_cpus=2).start()
    try:
        list(plan_many(paths[:4], cfg, runner=runner))
        with Phase() as ph:
            outs = list(plan_many(paths, cfg, runner=runner))
        print(f"tasks   : {len(outs) / ph.wall:.3f} objects/s; {ph.line()}")
        ray.data.DataContext.get_current().enable_progress_bars = False
        rows = [{"path": p, "cfg": json.dumps(cfg.to_dict())} for p in paths]
        ds = ray.data.from_items(rows[:4]).map(_ray_data_plan, num_cpus=1, concurrency=2)
        list(ds.iter_rows())
        with Phase() as ph:
            ds = ray.data.from_items(rows).map(_ray_data_plan, num_cpus=1, concurrency=2)
            got = list(ds.iter_rows())
        print(f"Ray Data: {len(got) / ph.wall:.3f} objects/s; {ph.line()}")
    finally:
        runner.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="throughput,cluster,memory,resume")
    ap.add_argument("--big", type=int, default=10_000, help="objects of the large memory run")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} CPUs, load {loadavg()}")
    for part in args.parts.split(","):
        t = time.perf_counter()
        if part == "throughput":
            part_throughput()
        elif part == "cluster":
            part_throughput(cluster=True)
        elif part == "memory":
            part_memory(args.big)
        elif part == "resume":
            part_resume()
        elif part == "raydata":
            part_raydata()
        else:
            raise SystemExit(f"unknown part {part!r}")
        print(f"({part}: {time.perf_counter() - t:.0f} s)\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
