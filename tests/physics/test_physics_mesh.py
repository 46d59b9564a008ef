"""Mesh trials in MuJoCo on solids made here (issue 24, 3D half).

Tolerances: a grasp's outcome is a reason string (exact); pad gaps are
compared to the solid's width within 1.5 mm (pad penetration and the convex
pieces' rounding are well under that); lifts within half the 10 cm lift.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("mujoco")
trimesh = pytest.importorskip("trimesh")

from mabgrasp.mesh.grippers import GRIPPERS, Gripper  # noqa: E402
from mabgrasp.physics.mesh_scene import build_mesh_scene  # noqa: E402
from mabgrasp.physics.mesh_trial import MeshTrialPose, run_mesh_trial  # noqa: E402

FRANKA = GRIPPERS["franka"]
#: A narrow gripper whose open inner pad fits in the ring's hole.
NARROW = Gripper("narrow", 0.03, 0.002, 0.018, 0.02, 0.008, 0.03)


def _quat_of(axis, approach) -> tuple:
    from mabgrasp.mesh.model import quaternion_wxyz

    a = np.asarray(axis, float)
    b = np.asarray(approach, float)
    return tuple(quaternion_wxyz(np.stack([a, b, np.cross(a, b)], axis=1)))


def _pose(centre, axis=(1, 0, 0), approach=(0, 0, -1), mu=0.5) -> MeshTrialPose:
    return MeshTrialPose(
        object_pos=(0.0, 0.0, 0.0),
        object_quat=(1.0, 0.0, 0.0, 0.0),
        hand_pos=tuple(centre),
        hand_quat=_quat_of(axis, approach),
        mu=mu,
    )


def _box(extents) -> list:
    return [np.asarray(trimesh.creation.box(extents=extents).vertices)]


def _closed_gap(scene, frames) -> float:
    """Distance (m) between the pads' inner faces at the end of the close."""
    close = [f for f in frames if f[0] == "close"]
    q = close[-1][2][scene.model.jnt_qposadr[scene.pad_joints[1]]]
    return 2.0 * float(q) - scene.gripper.pad_depth


def test_a_box_grasped_across_its_faces_holds():
    scene = build_mesh_scene(_box((0.04, 0.04, 0.06)), FRANKA)
    out, frames = run_mesh_trial(scene, _pose((0.0, 0.0, 0.01)), record_every=10)
    assert out.reason == "held", out
    assert out.lifted == pytest.approx(0.10, abs=0.05)
    assert _closed_gap(scene, frames) == pytest.approx(0.04, abs=0.0015)


def test_a_grasp_across_a_spheres_diameter_holds_and_slips_without_friction():
    ball = [np.asarray(trimesh.creation.icosphere(subdivisions=2, radius=0.025).vertices)]
    scene = build_mesh_scene(ball, FRANKA)
    held, _ = run_mesh_trial(scene, _pose((0.0, 0.0, 0.0)))
    assert held.reason == "held", held
    slipped, _ = run_mesh_trial(scene, _pose((0.0, 0.0, 0.0), mu=0.0))
    assert slipped.reason == "dropped", slipped
    assert slipped.lifted < 0.05


def test_an_object_heavier_than_the_grip_holds_slips_out_on_the_lift():
    from mabgrasp.physics.mesh_scene import MeshSettings

    # 4 x 4 x 6 cm at 20 000 kg/m^3 is 1.92 kg (18.8 N); the 40 N servo squeezes
    # 20 N on each of two sides, which at mu 0.2 hold 8 N at most. At
    # 500 kg/m^3 (0.05 kg) the same grasp holds.
    heavy = build_mesh_scene(_box((0.04, 0.04, 0.06)), FRANKA, settings=MeshSettings(20000.0))
    out, _ = run_mesh_trial(heavy, _pose((0.0, 0.0, 0.01), mu=0.2))
    assert out.reason == "dropped" and out.lifted < 0.05, out
    light = build_mesh_scene(_box((0.04, 0.04, 0.06)), FRANKA, settings=MeshSettings(500.0))
    assert run_mesh_trial(light, _pose((0.0, 0.0, 0.01), mu=0.2))[0].reason == "held"


def test_an_exploding_trial_is_a_failure_with_its_reason():
    from mabgrasp.physics.mesh_scene import MeshSettings

    # A 1e9 N servo on a 50 g box: MuJoCo's accelerations blow up.
    scene = build_mesh_scene(_box((0.04, 0.04, 0.06)), FRANKA, settings=MeshSettings(500.0, 1e9))
    out, _ = run_mesh_trial(scene, _pose((0.0, 0.0, 0.01)))
    assert not out.success and out.reason == "unstable"


def test_mesh_trials_do_not_depend_on_order():
    # Gravity is switched on mid-trial: the next trial must start without it.
    scene = build_mesh_scene(_box((0.04, 0.04, 0.06)), FRANKA)
    a = _pose((0.0, 0.0, 0.01))
    first, frames_a = run_mesh_trial(scene, a, record_every=50)
    run_mesh_trial(scene, _pose((0.0, 0.06, 0.0), mu=0.0))
    again, frames_b = run_mesh_trial(scene, a, record_every=50)
    assert first == again
    assert all(np.array_equal(x[2], y[2]) for x, y in zip(frames_a, frames_b, strict=True))


def test_an_object_wider_than_the_opening_fails_as_too_wide():
    scene = build_mesh_scene(_box((0.10, 0.04, 0.04)), FRANKA)  # Franka opens 8 cm
    out, _ = run_mesh_trial(scene, _pose((0.0, 0.0, 0.0)))
    assert out.reason == "too_wide" and not out.success


def test_an_axis_beside_the_object_misses():
    scene = build_mesh_scene(_box((0.04, 0.04, 0.04)), FRANKA)
    out, _ = run_mesh_trial(scene, _pose((0.0, 0.06, 0.0)))
    assert out.reason == "missed"


def test_a_palm_in_the_object_is_blocked():
    # Approach from above at mid-height of a 16 cm tall post: the palm face
    # (4.5 cm behind the pads' centre) is inside it, the open fingers are not.
    scene = build_mesh_scene(_box((0.04, 0.04, 0.16)), FRANKA)
    out, _ = run_mesh_trial(scene, _pose((0.0, 0.0, 0.0)))
    assert out.reason == "blocked"


def test_an_object_on_the_hands_way_in_fails_the_approach():
    # A 4 cm cube grasped across its faces from above, and a second piece of
    # the same body 13 cm up: clear of the hand at the grasp pose (the palm
    # block spans z 4.5-8.5 cm), on its way down (the palm meets it 3.5 cm
    # back along the approach).
    lid = np.asarray(trimesh.creation.box(extents=(0.04, 0.04, 0.02)).vertices) + (0, 0, 0.13)
    scene = build_mesh_scene(_box((0.04, 0.04, 0.04)) + [lid], FRANKA)
    out, _ = run_mesh_trial(scene, _pose((0.0, 0.0, 0.0)))
    assert out.reason == "approach", out
    # The same lid beside the path (8 cm off the approach line) is never met.
    aside = build_mesh_scene(_box((0.04, 0.04, 0.04)) + [lid + (0.0, 0.08, 0.0)], FRANKA)
    out, _ = run_mesh_trial(aside, _pose((0.0, 0.0, 0.0)))
    assert out.reason == "held", out


def ring_mesh(h: float = 0.02):
    """A 6 x 6 cm block with a 22 x 40 mm hole, leaving an 8 mm bar (a mug
    handle) at x in [22, 30] mm; ``h`` thick. Non-convex: its hull fills the hole."""
    outer = np.array([[-0.03, -0.03], [0.03, -0.03], [0.03, 0.03], [-0.03, 0.03]])
    inner = np.array([[0.0, -0.02], [0.022, -0.02], [0.022, 0.02], [0.0, 0.02]])
    ring = np.vstack([outer, inner])
    v = np.vstack([np.column_stack([ring, np.zeros(8)]), np.column_stack([ring, np.full(8, h)])])
    f = []
    for i in range(4):
        j = (i + 1) % 4
        o0, o1, i0, i1 = i, j, 4 + i, 4 + j
        f += [[o0, o1, i1], [o0, i1, i0]]  # bottom cap
        f += [[8 + o0, 8 + i1, 8 + o1], [8 + o0, 8 + i0, 8 + i1]]  # top cap
        f += [[o0, 8 + o1, o1], [o0, 8 + o0, 8 + o1]]  # outer wall
        f += [[i0, i1, 8 + i1], [i0, 8 + i1, 8 + i0]]  # inner wall
    m = trimesh.Trimesh(v, np.array(f), process=True)
    trimesh.repair.fix_normals(m)
    assert m.is_watertight and m.volume > 0
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_a_thin_handle_survives_the_decomposition(tmp_path, monkeypatch):
    from mabgrasp.physics.decompose import decompose

    monkeypatch.setenv("MABGRASP_COACD_CACHE", str(tmp_path))
    v, f = ring_mesh()
    pieces = decompose(v, f)
    assert len(pieces) >= 3
    scene = build_mesh_scene(pieces, NARROW)
    # Pads close along x on the bar: the inner one starts in the hole.
    out, frames = run_mesh_trial(scene, _pose((0.026, 0.0, 0.01)), record_every=10)
    assert out.reason == "held", out
    assert _closed_gap(scene, frames) == pytest.approx(0.008, abs=0.0015)
    # Cached as npz: the second call reads the same pieces back.
    assert len(list(tmp_path.glob("*.npz"))) == 1
    again = decompose(v, f)
    assert all(np.array_equal(a, b) for a, b in zip(pieces, again, strict=True))


@pytest.fixture(scope="module")
def box_model(tmp_path_factory):
    from mabgrasp.models.registry import build_model

    d = tmp_path_factory.mktemp("box")
    path = d / "box.ply"
    # Off the origin, so that turning about the origin and about the centre of
    # mass differ.
    box = trimesh.creation.box(extents=(0.05, 0.04, 0.07))
    box.apply_translation((0.03, -0.02, 0.01))
    box.export(path)
    from mabgrasp.mesh.config import MeshConfig

    return path, build_model(path, MeshConfig(n_grasps=20, grid=24))


def test_trials_are_deterministic_from_the_seed(box_model, tmp_path, monkeypatch):
    from mabgrasp.physics.mesh_adapter import mesh_trial_poses
    from mabgrasp.physics.simulate import TRIAL_START, simulate_grasp

    monkeypatch.setenv("MABGRASP_COACD_CACHE", str(tmp_path))
    _, model = box_model
    a = simulate_grasp(model, 0, 4, seed=3).to_dict()
    b = simulate_grasp(model, 0, 4, seed=3).to_dict()
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b
    p3 = mesh_trial_poses(model, 0, 4, 3, TRIAL_START)
    assert p3 == mesh_trial_poses(model, 0, 4, 3, TRIAL_START)
    assert p3 != mesh_trial_poses(model, 0, 4, 4, TRIAL_START)
    # Common random numbers: trial i of two arms puts the object in one pose.
    other = mesh_trial_poses(model, 1, 4, 3, TRIAL_START)
    assert [p.object_pos for p in p3] == [p.object_pos for p in other]
    assert [p.hand_pos for p in p3] != [p.hand_pos for p in other]


def test_draws_follow_the_plans_uncertainty_model(box_model):
    from mabgrasp.physics.mesh_adapter import mesh_trial_poses

    _, model = box_model
    cfg = model.config
    poses = mesh_trial_poses(model, 2, 400, 0, 1 << 43)
    g = np.array([p.hand_pos for p in poses]) - model.candidates.centers[2]
    mu = np.array([p.mu for p in poses])
    # Gripper translation ~ N(0, sigma_grasp_t^2 I), friction ~ N(mu_mean, mu_std):
    # 400 draws put the sample std within ~10% (3.5 standard errors).
    assert np.std(g, axis=0) == pytest.approx([cfg.sigma_grasp_t] * 3, rel=0.13)
    assert mu.mean() == pytest.approx(cfg.mu_mean, abs=3.5 * cfg.mu_std / 20)
    # Object rotation angle ~ sigma_r * chi(3): mean sigma_r * 2 sqrt(2 / pi).
    ang = [2 * math.acos(min(1.0, abs(p.object_quat[0]))) for p in poses]
    assert np.mean(ang) == pytest.approx(cfg.sigma_r * 2 * math.sqrt(2 / math.pi), rel=0.1)
    # The object turns about the centre of mass: it stays put under the rotation.
    com = np.asarray(model.com)
    t = []
    for p in poses:
        w, x, y, z = p.object_quat
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        t.append(r @ com + np.asarray(p.object_pos) - com)
    assert np.std(np.array(t), axis=0) == pytest.approx([cfg.sigma_t] * 3, rel=0.13)


def test_a_mesh_plan_end_to_end_through_the_cli(box_model, tmp_path, monkeypatch, capsys):
    from mabgrasp.cli.main import main

    monkeypatch.setenv("MABGRASP_COACD_CACHE", str(tmp_path))
    path, _ = box_model
    args = ["plan", str(path), "--grasps", "20", "--max-pulls", "200", "--mesh-grid", "24"]
    assert main([*args, "--json", "--simulate", "3"]) == 0
    d = json.loads(capsys.readouterr().out)
    sim = d["simulated"]
    assert sim["trials"] == 3 and sim["arm"] == d["best_arm"]
    assert sim["params"]["collision"] == "coacd"
    assert sim["params"]["gripper"]["name"] == d["gripper"]
    assert sum(sim["reasons"].values()) == 3
    f = tmp_path / "plan.json"
    f.write_text(json.dumps(d))
    assert main(["simulate", str(f), "--trials", "3", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)["simulated"]
    assert {k: again[k] for k in ("successes", "reasons", "seed", "params")} == {
        k: sim[k] for k in ("successes", "reasons", "seed", "params")
    }


@pytest.mark.ray
def test_a_store_of_mesh_plans_checked_as_ray_tasks_gives_the_serial_answers(box_model, tmp_path):
    import os

    import ray

    from mabgrasp.config.build import plan_configured
    from mabgrasp.config.resolve import resolve
    from mabgrasp.distributed.simulate import simulate_many
    from mabgrasp.physics.plans import provenance, read_plans, simulate_plan
    from mabgrasp.planning.output import plan_json

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    path, _ = box_model
    settings = {"problem": {"n_grasps": 20}, "mesh": {"grid": 24}, "stopping": {"max_pulls": 50}}
    cfg = resolve("stated", overrides=settings)
    problem, result, _ = plan_configured(cfg, str(path))
    assert problem.kind == "mesh"
    prov = provenance(cfg, str(path))
    rec = {
        "format": 1,
        "path": str(path),
        "sha256": prov["sha256"],
        "status": "ok",
        "config": {"settings": prov["settings"]},
        "result": plan_json(problem, result),
    }
    f = tmp_path / "results.jsonl"
    f.write_text(json.dumps(rec) + "\n")
    plans = read_plans(str(f))
    serial = simulate_plan(plans[0], 3)
    if not ray.is_initialized():
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    (got,) = list(simulate_many(plans, 3))
    assert "error" not in got, got
    serial["simulated"].pop("wall_s")
    got["simulated"].pop("wall_s")
    assert got["simulated"] == serial["simulated"]
    assert got["simulated"]["params"]["collision"] == "coacd"


@pytest.mark.filterwarnings("ignore:An input array is constant")
def test_the_mesh_study_pools_with_the_planar_analysis(box_model, tmp_path, monkeypatch):
    from mabgrasp.physics.experiment import analyse
    from mabgrasp.physics.mesh_experiment import mesh_object_study

    monkeypatch.setenv("MABGRASP_COACD_CACHE", str(tmp_path))
    path, _ = box_model
    kw = dict(n_grasps=20, spread=4, trials=2, baseline_trials=2, pulls=100)
    kw.update(screen_samples=10, random_picks=2, refine_samples=20)
    rec = mesh_object_study(str(path), **kw)
    assert rec["kind"] == "mesh" and len(rec["spread"]) == 4
    assert set(rec["picks"]) == {"thompson", "dexnet", "nominal", "random", "ferrari_canny"}
    assert all(len(r["outcomes"]) == r["trials"] for r in rec["spread"])
    fc = rec["picks"].pop("ferrari_canny")
    a = analyse([rec, rec])  # an object without a pick is left out of its pairs
    assert set(a["thompson_minus"]) == {"dexnet", "random", "nominal"}
    # The pick alone gives the full study's row (its trials depend on arm and seed).
    from mabgrasp.physics.mesh_experiment import ferrari_canny_pick

    alone = ferrari_canny_pick(str(path), 1.0, n_grasps=20, trials=2, refine_samples=20)
    assert {k: alone[k] for k in ("arm", "p_f", "outcomes", "epsilon")} == {
        k: fc[k] for k in ("arm", "p_f", "outcomes", "epsilon")
    }
    assert a["picks"]["random"]["objects"] == 2


def test_ferrari_canny_prefers_a_grasp_through_the_centre_of_mass(box_model):
    from mabgrasp.physics.mesh_adapter import ferrari_canny_3d

    _, model = box_model
    com = np.asarray(model.com)
    x, z = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    y = np.array([0.0, 1.0, 0.0])
    # Across the 5 cm faces: through the centre of mass, then 1.5 cm beside it.
    two = model.with_grasps(np.stack([com, com + 0.015 * y]), np.stack([x, x]), np.stack([z, z]))
    eps = ferrari_canny_3d(two)
    assert abs(two.candidates.normals[1, 0] @ x) == pytest.approx(1.0, abs=0.01)  # on the faces
    assert eps[0] > eps[1] > 0.0
    # No ball larger than the tangential reach of the cones (mu per unit normal force).
    mu = model.config.mu_mean
    assert eps[0] <= mu + 1e-9


def test_a_mesh_plan_of_a_changed_file_is_refused(box_model, tmp_path, capsys):
    from mabgrasp.cli.main import main

    path, _ = box_model
    plan = {"shape": str(path), "sha256": "0" * 64, "best_arm": 0, "seed": 0}
    f = tmp_path / "plan.json"
    f.write_text(json.dumps(plan))
    assert main(["simulate", str(f)]) == 2
    err = capsys.readouterr().err
    assert "has changed since it was planned" in err and len(err.strip().splitlines()) == 1
