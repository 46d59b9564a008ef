"""Benchmark of the 3D mesh grasp model (issue 23). Prints figures.

One core (BLAS limited to one thread before numpy loads). Times are wall-clock
and CPU (process) seconds: the machine is shared, and under load the CPU
figure is the one-core cost while the wall figure includes waiting.

    python experiments/bench_mesh.py [--mesh PATH] [--cold] [--quick]
    python experiments/bench_mesh.py --only cold       # CLI plan: cold, warm
    python experiments/bench_mesh.py --only compile    # compile CPU per function
    python experiments/bench_mesh.py --only dataset    # 26 meshes, 1 and 2 workers

``--cold`` also times a first plan in a fresh process with an empty numba
cache (compiling everything); ``--quick`` cuts repeats and the plan to 2,000
pulls. ``--only`` runs one part: ``cold``, ``compile`` and ``dataset`` are in
``bench_mesh_more.py``; ``--grasps`` and ``--pulls`` set their plans (default
1,000 and 10,000).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import psutil  # noqa: E402

HERE = Path(__file__).resolve().parent
# This checkout's mabgrasp, not an installed one (experiments/ is sys.path[0]).
sys.path.insert(0, str(HERE.parent))
MESHES = HERE.parents[1] / "shared" / "data" / "meshes"
DEFAULT_MESH = MESHES / "ocrtoc" / "blue_cup.ply"  # 20,000 faces, watertight
OPEN_SCANS = ["clear_box_2", "correction_fluid", "doraemon_bowl", "pen_container_1", "suger_1"]


def timed(fn, repeat=3):
    """Best wall and CPU seconds of ``repeat`` calls, and the last result."""
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus), out


def machine() -> str:
    mem = psutil.virtual_memory().total / 2**30
    load = os.getloadavg()
    return (
        f"machine: {os.cpu_count()} cores, {mem:.0f} GiB, load average "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}; one core used"
    )


def bench_sdf(path: Path, repeat: int) -> None:
    from mabgrasp.mesh.loading import load_mesh
    from mabgrasp.mesh.sdf import build_sdf

    m = load_mesh(path)
    build_sdf(m.vertices, m.faces)  # JIT / cache load
    w, c, s = timed(lambda: build_sdf(m.vertices, m.faces), repeat)
    print(
        f"SDF grid {s.shape} of {path.name} ({len(m.faces):,} faces), default grid 100, "
        f"padding 5: {w:.3f} s wall, {c:.3f} s CPU  (target <= 1 s)"
    )
    try:
        import trimesh

        if trimesh.ray.has_embree:
            tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
            nodes = s.origin + s.cell * np.indices(s.shape).reshape(3, -1).T
            w2, c2, _ = timed(lambda: tm.contains(nodes), 1)
            print(
                f"  for comparison, trimesh + embreex contains() (sign only, one ray) on the "
                f"same {nodes.shape[0]:,} nodes: {w2:.3f} s wall, {c2:.3f} s CPU"
            )
    except Exception as exc:  # a comparison only
        print(f"  trimesh + embreex comparison skipped: {exc}")
    try:
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(
            o3d.core.Tensor(m.vertices.astype(np.float32)),
            o3d.core.Tensor(m.faces.astype(np.uint32)),
        )
        nodes = (s.origin + s.cell * np.indices(s.shape).reshape(3, -1).T).astype(np.float32)
        q = o3d.core.Tensor(nodes)
        w3, c3, d3 = timed(lambda: scene.compute_signed_distance(q, nthreads=1).numpy(), 1)
        diff = np.abs(d3 - s.values.ravel()) / s.cell
        print(
            f"  for comparison, Open3D RaycastingScene.compute_signed_distance, one thread: "
            f"{w3:.3f} s wall, {c3:.3f} s CPU (|difference| p99.9 {np.percentile(diff, 99.9):.3f} "
            f"cells)"
        )
    except ImportError:
        print("  Open3D not installed: its comparison skipped")


def _ray_crossings(tri, points, direction):
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pv = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    ok = np.abs(det) > 1e-15
    e1, e2, pv, det, t0 = e1[ok], e2[ok], pv[ok], det[ok], tri[ok, 0]
    out = np.empty(points.shape[0], np.int64)
    for i, p in enumerate(points):
        tv = p - t0
        u = np.einsum("ij,ij->i", tv, pv) / det
        qv = np.cross(tv, e1)
        v = (qv @ direction) / det
        t = np.einsum("ij,ij->i", e2, qv) / det
        out[i] = np.count_nonzero((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0))
    return out


def _open3d_inside(mesh, pts):
    """Open3D RaycastingScene's sign (None if Open3D is not installed)."""
    try:
        import open3d as o3d
    except ImportError:
        return None
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.faces.astype(np.uint32)),
    )
    d = scene.compute_signed_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    return d < 0


def bench_sign(n_points: int) -> None:
    """Sign on the open scans against points whose parity seven random rays agree on."""
    from mabgrasp.mesh import sdf as sdfmod
    from mabgrasp.mesh import sign as signmod
    from mabgrasp.mesh.loading import load_mesh

    print(
        f"SDF sign on the 5 non-watertight OCRTOC scans ({n_points} random points each; "
        "'known' = 7 random-direction rays agree; points within half a cell of the surface "
        "left out):"
    )
    for name in OPEN_SCANS:
        path = MESHES / "ocrtoc" / f"{name}.ply"
        if not path.exists():
            print(f"  {name}: missing")
            continue
        m = load_mesh(path)
        s = sdfmod.build_sdf(m.vertices, m.faces)
        rng = np.random.default_rng(3)
        pts = rng.uniform(m.vertices.min(0), m.vertices.max(0), size=(n_points, 3))
        dirs = rng.normal(size=(7, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        tri = m.vertices[m.faces]
        odd = np.stack([_ray_crossings(tri, pts, d) % 2 for d in dirs])
        known_in, known_out = odd.all(0), (odd == 0).all(0)
        d = s(pts)
        clear = np.abs(d) > 0.5 * s.cell
        # One axis only (z, both directions must agree), for comparison.
        g = (tri - s.origin) / s.cell
        votes = np.zeros(s.shape, np.int8)
        signmod._votes_axis(g, np.asarray(s.shape, np.int64), 2, votes)
        z_in = votes == 2
        node = np.clip(np.rint((pts - s.origin) / s.cell).astype(int), 0, np.array(s.shape) - 1)
        z_pt = z_in[tuple(node.T)]
        six_in = d < 0
        ki, ko = known_in & clear, known_out & clear
        o3d_in = _open3d_inside(m, pts)
        o3d_txt = ""
        if o3d_in is not None:
            o3d_txt = f"; Open3D {np.mean(o3d_in[ki]):.3f} / {np.mean(~o3d_in[ko]):.3f}"
        print(
            f"  {name:17s} known inside {ki.sum():3d}, outside {ko.sum():3d}, read right by: "
            f"six votes {np.mean(six_in[ki]):.3f} / {np.mean(~six_in[ko]):.3f}, "
            f"z axis only {np.mean(z_pt[ki]):.3f} / {np.mean(~z_pt[ko]):.3f}{o3d_txt}"
        )


def bench_kernel(model, n_pulls: int) -> None:
    from mabgrasp.mesh.kernel import evaluate_batch

    cfg = model.config
    field = model.shape_field
    k = model.n_arms
    arms = np.repeat(np.arange(k, dtype=np.int64), n_pulls)
    pulls = np.tile(np.arange(n_pulls, dtype=np.int64), k)
    for closure in ("lp", "nguyen"):
        for noisy in (True, False):
            model.config = cfg.replace(closure=closure)
            model.shape_field = field if noisy else None
            s = model.sampler(0)
            grids, slots = s._deltas(arms, pulls)
            out = np.empty(arms.size)
            evaluate_batch(grids, slots, arms[:8], pulls[:8], s.kernel, out[:8])
            w, c, _ = timed(
                lambda s=s, g=grids, sl=slots, o=out: evaluate_batch(
                    g, sl, arms, pulls, s.kernel, o
                ),
                2,
            )
            print(
                f"  kernel, closure={closure:6s} shape noise {'on ' if noisy else 'off'}: "
                f"{arms.size / w:9,.0f} samples/s wall, {arms.size / c:9,.0f} CPU  "
                f"(P_F mean {out.mean():.3f}; target >= 100,000)"
            )
    model.config, model.shape_field = cfg, field


def bench_shapes(model, repeat: int) -> None:
    s = model.sampler(0)
    f = model.shape_field
    ids = np.arange(256, dtype=np.int64)
    s.shape_samples(ids[:32])
    w, c, _ = timed(lambda: s.shape_samples(ids), repeat)
    print(
        f"shape samples, field {f.shape} = {f.size:,} nodes at {f.cell * 1000:.1f} mm over "
        f"the default grid: {256 / w:,.0f} samples/s wall, {256 / c:,.0f} CPU (target >= 100)"
    )


def plan_once(path: str, n_grasps: int, budget: int) -> tuple[float, float, float]:
    from mabgrasp.mesh.config import MeshConfig
    from mabgrasp.mesh.model import build
    from mabgrasp.planning.planner import Planner, build_stopping

    t0 = time.perf_counter()
    model = build(path, MeshConfig(n_grasps=n_grasps))
    t1 = time.perf_counter()
    res = Planner(model.sampler(0), "thompson", build_stopping(budget), seed=0, fused=False).run()
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, float(getattr(res, "total_pulls", budget))


def bench_plan(path: Path, n_grasps: int, budget: int, cold: bool) -> None:
    code = (
        f"import sys, time; t=time.perf_counter(); sys.path.insert(0, {str(HERE)!r}); "
        f"from bench_mesh import plan_once; b, p, _ = plan_once({str(path)!r}, {n_grasps}, "
        f"{budget}); print(time.perf_counter() - t, b, p)"
    )
    env = dict(os.environ)
    runs = [("first plan in a fresh process (numba cache warm)", env)]
    if cold:
        env_cold = dict(env, NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix="numba-cold-"))
        runs.append(("cold: fresh process, empty numba cache (compiles everything)", env_cold))
    for label, e in runs:
        w = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-c", code],
            env=e,
            capture_output=True,
            text=True,
            cwd=str(HERE.parent),
        )
        total = time.perf_counter() - w
        if out.returncode:
            print(f"  {label}: failed: {out.stderr.strip().splitlines()[-1:]}")
            continue
        inner, b, p = (float(x) for x in out.stdout.split()[-3:])
        print(
            f"  {label}: {total:.1f} s end to end (imports {total - inner:.1f} s, "
            f"build {b:.1f} s, plan {p:.1f} s)"
        )
    plan_once(str(path), n_grasps, budget)
    w, c, (b, p, _) = timed(lambda: plan_once(str(path), n_grasps, budget), 1)
    print(
        f"  warm (same process again): {w:.2f} s wall, {c:.2f} s CPU (build {b:.2f} s, plan "
        f"{p:.2f} s; target <= 5 s)"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mesh", default=str(DEFAULT_MESH))
    ap.add_argument("--cold", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--only", choices=("sdf", "kernel", "plan", "sign", "cold", "compile", "dataset")
    )
    ap.add_argument("--grasps", type=int, default=1000)
    ap.add_argument("--pulls", type=int, default=10_000)
    args = ap.parse_args()
    path = Path(args.mesh)
    if args.only in ("cold", "compile", "dataset"):
        import bench_mesh_more as more

        print(machine())
        if args.only == "cold":
            more.bench_cold_cli(path, args.grasps, args.pulls)
        elif args.only == "compile":
            more.bench_compile(path, args.grasps, args.pulls)
        else:
            more.bench_dataset(args.grasps, args.pulls)
        print(machine())
        return
    repeat = 1 if args.quick else 3
    print(machine())
    if args.only in (None, "sdf"):
        bench_sdf(path, repeat)
    from mabgrasp.mesh.config import MeshConfig
    from mabgrasp.mesh.model import build

    if args.only in (None, "kernel"):
        model = build(path, MeshConfig(n_grasps=1000))
        print(f"model: {model.n_arms} candidates on {path.name}")
        bench_kernel(model, 16 if args.quick else 64)
        bench_shapes(model, repeat)
    if args.only in (None, "plan"):
        budget = 2000 if args.quick else 10_000
        print(f"plan: 1000 grasps x {budget:,} pulls, Thompson, Planner (fused=False):")
        bench_plan(path, 1000, budget, args.cold)
    if args.only in (None, "sign"):
        bench_sign(150 if args.quick else 300)
    print(machine())


if __name__ == "__main__":
    main()
