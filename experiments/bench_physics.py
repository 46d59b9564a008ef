"""Benchmark of the physics check: one trial's time, and the collision geometry.

    python experiments/bench_physics.py [--dataset DIR] [--objects 5] [--trials 20]
    python experiments/bench_physics.py --mesh [--dataset DIR] [--objects 5] [--trials 20]

Prints, with the machine's size:

* seconds per trial on one core (wall and CPU time of this process, scene
  build excluded, BLAS on one thread) over the top grasp of ``--objects``
  Kimia-99 shapes, ``--trials`` trials each; target 0.3 s;
* collision geometry, measured: the exact convex decomposition (the default)
  against the outline's single convex hull (what MuJoCo would collide if the
  prism were one mesh geom): pieces, scene build time, trial time, the area
  the hull adds, and where the pads stop on a C-shaped prism whose mouth the
  grasp axis crosses (a thin part and a concavity that must survive).

With ``--mesh``, the 3D part on five OCRTOC meshes: one mesh trial's time on
one core with the CoACD pieces, the decomposition's time (uncached unless
``--cached``), and the
same trials with the mesh's single convex hull and with MuJoCo's own SDF
collision of the whole mesh; and where pads closing on the mug's 15 mm
handle stop with each.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from paths import KIMIA99, OCRTOC  # noqa: E402


def _machine() -> str:
    import psutil

    return f"{os.cpu_count()} cores, {psutil.virtual_memory().total / 2**30:.0f} GiB"


def _hull(pieces: list[np.ndarray]) -> list[np.ndarray]:
    from scipy.spatial import ConvexHull

    pts = np.vstack(pieces)
    return [pts[ConvexHull(pts).vertices]]


def _time_trials(scene, poses) -> tuple[float, float, list]:
    from mabgrasp.physics.simulate import run_trials

    w, c = time.perf_counter(), time.process_time()
    outs = run_trials(scene, poses)
    return ((time.perf_counter() - w) / len(poses), (time.process_time() - c) / len(poses), outs)


def _c_shape_stop(pieces_2d: list[np.ndarray]) -> float:
    """Half the pads' final gap (m) when the axis runs through a C's mouth."""
    from mabgrasp.physics.scene import build_scene, prism_geometry
    from mabgrasp.physics.trial import TrialPose, run_trial

    scene = build_scene(prism_geometry(pieces_2d, 0.03))
    pose = TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.5)
    steps = int(round(0.05 / scene.cfg.timestep))
    _, frames = run_trial(scene, pose, record_every=steps)
    last_close = [f for f in frames if f[0] == "close"][-1]
    q = last_close[2][scene.model.jnt_qposadr[scene.pad_joints[1]]]
    return float(q - scene.cfg.pad_thickness / 2)


def _sdf_scene(mesh, gripper, cfg):
    """The mesh trial's scene with the whole mesh as one MuJoCo SDF geom
    (MuJoCo 4.1 collides ``type="sdf"`` mesh geoms by the mesh's own distance)."""
    from mabgrasp.physics.engine import require_mujoco
    from mabgrasp.physics.mesh_scene import (
        MeshScene,
        MeshSettings,
        build_mesh_scene,
        mesh_scene_xml,
    )
    from mabgrasp.physics.scene import mjcf_floats as _fmt

    mujoco = require_mujoco()
    ref = build_mesh_scene([mesh.vertices], gripper, cfg)
    xml = mesh_scene_xml(ref.obj, gripper, cfg, MeshSettings())
    head = f'<mesh name="piece0" vertex="{_fmt(mesh.vertices)}"'
    assert head in xml
    xml = xml.replace(head, f'{head} face="{_fmt(mesh.faces)}"')
    xml = xml.replace('type="mesh" mesh="piece0"', 'type="sdf" mesh="piece0"')
    model = mujoco.MjModel.from_xml_string(xml)
    fields = {k: getattr(ref, k) for k in ref.__dataclass_fields__}
    fields.update(model=model, data=mujoco.MjData(model))
    return MeshScene(**fields)


def _handle_gap(scene) -> tuple[float, str]:
    """Pads' gap (m) at the end of the close on the OCRTOC mug's handle (a 15 mm
    bar), and the trial's outcome (with the hull, the pads meet its slanted faces
    and squeeze the mug out, then close on nothing: the gap is then meaningless)."""
    from mabgrasp.mesh.model import quaternion_wxyz
    from mabgrasp.physics.mesh_trial import MeshTrialPose, run_mesh_trial

    r = np.stack([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], axis=1)
    pose = MeshTrialPose((0, 0, 0), (1, 0, 0, 0), (0.06, -0.0007, 0.0), quaternion_wxyz(r), 0.5)
    out, frames = run_mesh_trial(scene, pose, record_every=5)
    q = [f for f in frames if f[0] == "close"][-1][2][scene.model.jnt_qposadr[scene.pad_joints[1]]]
    return 2.0 * float(q) - scene.gripper.pad_depth, out.reason


def mesh_bench(args) -> int:
    """The 3D part: one mesh trial's time, and CoACD against hull and SDF."""
    from threadpoolctl import threadpool_limits

    from mabgrasp.mesh.config import MeshConfig
    from mabgrasp.mesh.grippers import GRIPPERS
    from mabgrasp.models.registry import build_model
    from mabgrasp.physics.config import TrialConfig
    from mabgrasp.physics.decompose import Decomposition, decompose
    from mabgrasp.physics.engine import engine_version
    from mabgrasp.physics.mesh_adapter import mesh_trial_poses
    from mabgrasp.physics.mesh_scene import build_mesh_scene
    from mabgrasp.physics.simulate import TRIAL_START
    from mabgrasp.planning.planner import plan

    print(f"machine: {_machine()}; {engine_version()}; one process, BLAS on one thread")
    cfg = TrialConfig()
    names = ["blue_cup", "doraemon_bowl", "stapler_1", "shampoo", "mini_claw_hammer_1"]
    files = [Path(args.dataset) / f"{n}.ply" for n in names][: args.objects]
    print(
        f"\n{'mesh':20s} {'pieces':>6s} {'decomp s':>8s} {'build s':>8s} {'trial s':>8s} "
        f"{'cpu s':>7s} {'held':>4s} | hull {'trial s':>7s} {'held':>4s} | "
        f"sdf {'build s':>7s} {'trial s':>7s} {'held':>4s}"
    )
    cpu_all = []
    with threadpool_limits(1):
        for f in files:
            model = build_model(str(f), MeshConfig(n_grasps=200))
            arm = plan(model, "thompson", max_pulls=2000, seed=0).best_arm
            poses = mesh_trial_poses(model, arm, args.trials, 0, TRIAL_START)
            t = time.perf_counter()
            pieces = decompose(
                model.mesh.vertices, model.mesh.faces, Decomposition(), cache=args.cached
            )
            dec = time.perf_counter() - t
            t = time.perf_counter()
            scene = build_mesh_scene(pieces, model.gripper, cfg)
            build = time.perf_counter() - t
            wall, cpu, outs = _time_trials(scene, poses)
            cpu_all.append(cpu)
            hull = build_mesh_scene(_hull([model.mesh.vertices]), model.gripper, cfg)
            h_wall, _, h_outs = _time_trials(hull, poses)
            t = time.perf_counter()
            sdf = _sdf_scene(model.mesh, model.gripper, cfg)
            s_build = time.perf_counter() - t
            n_sdf = max(2, args.trials // 5)  # slow: fewer trials
            s_wall, _, s_outs = _time_trials(sdf, poses[:n_sdf])
            print(
                f"{f.stem:20s} {len(pieces):6d} {dec:8.1f} {build:8.3f} {wall:8.3f} {cpu:7.3f} "
                f"{sum(o.success for o in outs):4d} | hull {h_wall:7.3f} "
                f"{sum(o.success for o in h_outs):4d} | sdf {s_build:7.3f} {s_wall:7.3f} "
                f"{sum(o.success for o in s_outs):3d}/{n_sdf}"
            )
            if f.stem == "blue_cup":
                franka = GRIPPERS["franka"]
                gaps = {
                    "coacd": _handle_gap(build_mesh_scene(pieces, franka, cfg)),
                    "hull": _handle_gap(
                        build_mesh_scene(_hull([model.mesh.vertices]), franka, cfg)
                    ),
                    "sdf": _handle_gap(_sdf_scene(model.mesh, franka, cfg)),
                }
                handle = ", ".join(f"{k} {1000 * v:.1f} mm ({r})" for k, (v, r) in gaps.items())
    print(
        f"\none mesh trial: {np.mean(cpu_all):.3f} s CPU on one core (mean of {len(cpu_all)} "
        f"meshes x {args.trials} trials, CoACD pieces; target 0.3 s)"
    )
    if "blue_cup" in [f.stem for f in files]:
        print(f"pads closing on the mug's 15 mm handle stop at: {handle}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default=None)
    ap.add_argument("--objects", type=int, default=5)
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--mesh", action="store_true", help="the 3D part, on OCRTOC meshes")
    ap.add_argument(
        "--cached",
        action="store_true",
        help="with --mesh: read decompositions from the cache (decomp s is then the read)",
    )
    args = ap.parse_args(argv)
    if args.mesh:
        args.dataset = args.dataset or str(OCRTOC)
        return mesh_bench(args)
    args.dataset = args.dataset or str(KIMIA99)

    from threadpoolctl import threadpool_limits

    from mabgrasp.physics.config import TrialConfig
    from mabgrasp.physics.engine import engine_version
    from mabgrasp.physics.geometry import convex_pieces, outline, signed_area
    from mabgrasp.physics.scene import build_scene, prism_geometry
    from mabgrasp.physics.simulate import trial_poses
    from mabgrasp.planar.quality.reward import _pose_center
    from mabgrasp.planar.shapes import dataset_files
    from mabgrasp.planning.planner import as_problem, plan

    print(f"machine: {_machine()}; {engine_version()}; one process, BLAS on one thread")
    cfg = TrialConfig()
    files = dataset_files(args.dataset)
    step = max(1, len(files) // args.objects)
    rows = []
    with threadpool_limits(1):
        for f in files[::step][: args.objects]:
            problem = as_problem(str(f), n_grasps=200, seed=0)
            arm = plan(problem, "thompson", max_pulls=2000, seed=0).best_arm
            poses = trial_poses(problem, arm, args.trials, 0, cfg)
            poly = outline(problem.shape.sdf, cfg.outline_tolerance)
            row = {"shape": f.stem, "area": signed_area(poly)}
            for kind, pieces in (("pieces", convex_pieces(poly)), ("hull", None)):
                if pieces is None:
                    pieces = _hull(convex_pieces(poly))
                    row["hull_area"] = signed_area(pieces[0])
                t = time.perf_counter()
                scene = build_scene(
                    prism_geometry(pieces, cfg.thickness, _pose_center(problem), cfg.cell_size), cfg
                )
                build = time.perf_counter() - t
                wall, cpu, outs = _time_trials(scene, poses)
                row[kind] = {
                    "n": len(pieces),
                    "build": build,
                    "wall": wall,
                    "cpu": cpu,
                    "held": sum(o.success for o in outs),
                }
            rows.append(row)
    print(
        f"\n{'shape':16s} {'pieces':>6s} {'build s':>8s} {'trial s':>8s} {'cpu s':>7s} "
        f"{'held':>5s} | hull: {'trial s':>8s} {'held':>5s} {'area +%':>7s}"
    )
    for r in rows:
        p, h = r["pieces"], r["hull"]
        print(
            f"{r['shape']:16s} {p['n']:6d} {p['build']:8.3f} {p['wall']:8.3f} {p['cpu']:7.3f} "
            f"{p['held']:5d} | hull: {h['wall']:8.3f} {h['held']:5d} "
            f"{100 * (r['hull_area'] / r['area'] - 1):7.1f}"
        )
    wall = np.mean([r["pieces"]["wall"] for r in rows])
    cpu = np.mean([r["pieces"]["cpu"] for r in rows])
    print(
        f"\none trial: {wall:.3f} s wall, {cpu:.3f} s CPU on one core "
        f"(mean of {len(rows)} objects x {args.trials} trials; target 0.3 s)"
    )

    # A C opening to +x (6 x 6 cm, 1 cm walls): the axis runs along x through the mouth.
    c_shape = np.array(
        [
            [-0.03, -0.03],
            [0.03, -0.03],
            [0.03, -0.02],
            [-0.02, -0.02],
            [-0.02, 0.02],
            [0.03, 0.02],
            [0.03, 0.03],
            [-0.03, 0.03],
        ]
    )
    exact = _c_shape_stop(convex_pieces(c_shape))
    hull = _c_shape_stop(_hull([c_shape]))
    print(
        f"C-shaped prism, axis through its mouth: the pads close to {2 * exact * 100:.1f} cm "
        f"apart with the convex pieces (they pinch the 1 cm back wall, the C sliding over), "
        f"to {2 * hull * 100:.1f} cm with the single hull (the mouth filled in: 6 cm)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
