"""The mesh grasp model on analytic solids: closure, candidates, contacts,
reproducibility and equivariance under a rigid motion."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mabgrasp.errors import MeshError
from mabgrasp.mesh.config import MeshConfig
from mabgrasp.mesh.grippers import GRIPPERS
from mabgrasp.mesh.kernel import exp_so3
from mabgrasp.mesh.loading import mesh_from_arrays
from mabgrasp.mesh.model import build, quaternion_wxyz
from mabgrasp.models.contract import GraspModel

from .solids import box, sphere

#: No noise at all: a pull is the mean shape's geometry at mu = 0.5.
EXACT = MeshConfig(
    grid=48,
    shape_noise=0.0,
    sigma_t=0.0,
    sigma_r=0.0,
    sigma_grasp_t=0.0,
    sigma_grasp_r=0.0,
    mu_std=0.0,
    n_grasps=100,
)


def _rewards(model, n=16):
    s = model.sampler(0)
    k = model.n_arms
    return s.pull(np.repeat(np.arange(k), n), np.tile(np.arange(n), k)).reshape(k, n)


def test_face_centred_box_grasp_closes_and_a_corner_grasp_does_not():
    m = build(box((0.04, 0.04, 0.06)), EXACT)
    down = [0.0, 0.0, -1.0]
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    g = m.with_grasps(
        centers=[[0.0, 0.0, 0.0], [0.015, -0.015, 0.0]],
        axes=[[1.0, 0.0, 0.0], d],
        approaches=[down, down],
    )
    r = _rewards(g)
    assert (r[0] == 1).all()  # contacts on opposite faces, line along both normals
    assert (r[1] == 0).all()  # across a corner: 45 deg off each face's normal
    width = np.linalg.norm(g.candidates.contacts[0, 1] - g.candidates.contacts[0, 0])
    assert abs(width - 0.04) < 0.25 * m.sdf.cell


def test_any_sphere_diameter_closes():
    m = build(sphere(0.025, 4), EXACT.replace(n_grasps=10))
    rng = np.random.default_rng(5)
    a = rng.normal(size=(40, 3))
    b = np.cross(a, rng.normal(size=(40, 3)))
    g = m.with_grasps(np.zeros((40, 3)), a, b)
    assert (_rewards(g, 4) == 1).all()


def test_plate_wider_than_opening_and_thinner_than_min_width_has_no_candidate(tmp_path):
    # 120 mm plate (wider than the 85 mm opening) 4 mm thick; a gripper whose
    # pads hold nothing under 6 mm. With a 2 mm minimum it grasps the plate.
    plate = box((0.12, 0.12, 0.004))
    wide_pads = GRIPPERS["robotiq-2f85"].to_dict() | {"name": "thick", "min_width": 0.006}
    (tmp_path / "thick.json").write_text(__import__("json").dumps(wide_pads))
    cfg = EXACT.replace(grid=96, gripper=str(tmp_path / "thick.json"))
    with pytest.raises(MeshError, match="no candidate"):
        build(plate, cfg)
    assert build(plate, cfg.replace(gripper="robotiq-2f85")).n_arms > 0


def test_object_larger_than_the_gripper_everywhere_says_so():
    with pytest.raises(MeshError, match="larger than the gripper"):
        build(box((0.12, 0.12, 0.12)), EXACT)


@pytest.fixture(scope="module")
def noisy_box():
    return build(box((0.03, 0.05, 0.07)), MeshConfig(grid=48, n_grasps=150, seed=3))


def test_contract_and_output(noisy_box):
    m = noisy_box
    assert isinstance(m, GraspModel) and m.kind == "mesh"
    f = m.features()
    assert f.unit == "m" and f.centers.shape == (m.n_arms, 3)
    g = m.grasp(0)
    r = np.array(g["rotation"])
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) > 0
    np.testing.assert_allclose(r[:, 0], g["axis"])
    # The quaternion (w, x, y, z) rotates e_x to the closing axis.
    w, x, y, z = g["quaternion"]
    q_rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    np.testing.assert_allclose(q_rot, r, atol=1e-9)
    assert len(m.fingerprint()) == 64
    assert (
        m.fingerprint()
        != build(box((0.03, 0.05, 0.07)), m.config.replace(sigma_t=0.004)).fingerprint()
    )


def test_contacts_on_the_surface_and_width_within_opening(noisy_box):
    """Sampled contacts with shape noise off lie within 0.3 cells of the mesh
    (distance to a dense sample of its faces, spacing < 0.1 mm); every width
    is at most the opening."""
    m = build(box((0.03, 0.05, 0.07)), noisy_box.config.replace(shape_noise=0.0))
    status, geo, _ = m.sampler(1).simulate(np.repeat(np.arange(40), 5), np.tile(np.arange(5), 40))
    ok = status == 0
    assert ok.mean() > 0.3
    pts = np.concatenate([geo[ok, :3], geo[ok, 3:6]])
    rng = np.random.default_rng(0)
    tri = m.mesh.vertices[m.mesh.faces]
    f = rng.integers(0, len(tri), 400_000)
    u = rng.random((400_000, 2))
    u[u.sum(1) > 1] = 1 - u[u.sum(1) > 1]
    surf = tri[f, 0] + u[:, :1] * (tri[f, 1] - tri[f, 0]) + u[:, 1:] * (tri[f, 2] - tri[f, 0])
    dist, _ = cKDTree(surf).query(pts)
    assert dist.max() < 0.3 * m.sdf.cell, dist.max() / m.sdf.cell
    widths = np.linalg.norm(geo[ok, 3:6] - geo[ok, :3], axis=1)
    assert widths.max() <= m.gripper.max_width
    assert (m.candidates.widths <= m.gripper.max_width).all()


def test_same_seed_same_candidates_and_rewards(noisy_box):
    m = noisy_box
    again = build(box((0.03, 0.05, 0.07)), m.config)
    np.testing.assert_array_equal(m.candidates.centers, again.candidates.centers)
    arms = np.arange(m.n_arms).repeat(3)
    pulls = np.tile([0, 7, 40], m.n_arms)
    a = m.sampler(9).pull(arms, pulls)
    # One at a time, in reverse, on a fresh sampler: the same rewards.
    s = again.sampler(9)
    b = np.array([s.pull(arms[i : i + 1], pulls[i : i + 1])[0] for i in range(len(arms))][::-1])
    np.testing.assert_array_equal(a, b[::-1])
    assert 0.05 < a.mean() < 0.95
    assert not np.array_equal(a, m.sampler(10).pull(arms, pulls))


def test_equivariance_under_a_rigid_motion():
    """Rotating and translating the mesh moves the grasps with it and keeps
    each grasp's P_F within Monte-Carlo error (shape noise off: the camera is
    fixed in the world, so with it on the observation would change)."""
    cfg = MeshConfig(grid=64, shape_noise=0.0, n_grasps=40, seed=2)
    base = box((0.03, 0.05, 0.07))
    rot = exp_so3(0.4, -0.9, 0.3)
    shift = np.array([0.1, -0.05, 0.2])
    moved = mesh_from_arrays(base.vertices @ rot.T + shift, base.faces, name="moved")
    a = build(base, cfg)
    b = build(moved, cfg)
    c = a.candidates
    bm = b.with_grasps(c.centers @ rot.T + shift, c.axes @ rot.T, c.approaches @ rot.T)
    ok = np.linalg.norm(bm.candidates.contacts[:, 0], axis=1) > 0
    assert ok.mean() > 0.8
    np.testing.assert_allclose(
        bm.candidates.contacts[ok] - shift, c.contacts[ok] @ rot.T, atol=0.5 * a.sdf.cell
    )
    n = 400
    pa = a.sampler(4).brute_force(n)
    pb = bm.sampler(4).brute_force(n)
    se = np.sqrt(np.maximum(pa * (1 - pa), 0.02) * 2 / n)
    assert np.all(np.abs(pa - pb)[ok] < 4.5 * se[ok]), np.max(np.abs(pa - pb)[ok] / se[ok])
    # The distribution over the candidates too (means within 3 pooled SE).
    assert abs(pa.mean() - pb.mean()) < 3 * np.sqrt(2 / (n * len(pa)))


def test_quaternion_of_identity_and_half_turn():
    np.testing.assert_allclose(quaternion_wxyz(np.eye(3)), [1, 0, 0, 0])
    np.testing.assert_allclose(
        quaternion_wxyz(np.diag([1.0, -1.0, -1.0])), [0, 1, 0, 0], atol=1e-12
    )


def test_draw_renders_a_png_headless(noisy_box, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mabgrasp.mesh.draw import save_png

    save_png(noisy_box, str(tmp_path / "g.png"), [0, 1, 2])
    assert (tmp_path / "g.png").stat().st_size > 10_000
    fig, ax = plt.subplots()  # a 2D axes is replaced by a 3D one in place
    noisy_box.draw(ax, [0])
    assert any(hasattr(a, "zaxis") for a in fig.axes)
    plt.close(fig)


def test_sampler_pickles_and_independent_sampling_reproduces(noisy_box):
    import pickle

    s = noisy_box.sampler(5)
    arms = np.arange(noisy_box.n_arms).repeat(2)
    pulls = np.tile([0, 33], noisy_box.n_arms)
    a = s.pull(arms, pulls)
    b = pickle.loads(pickle.dumps(s)).pull(arms, pulls)  # as Ray ships it to a worker
    np.testing.assert_array_equal(a, b)
    ind = noisy_box.sampler(5, crn=False)
    c = ind.pull(arms[:60], pulls[:60])
    np.testing.assert_array_equal(c, noisy_box.sampler(5, crn=False).pull(arms[:60], pulls[:60]))
    assert c.dtype == np.float64 and set(np.unique(c)) <= {0.0, 1.0}


def test_a_plan_json_reads_back_with_its_3d_grasp(noisy_box):
    # The jobs client and the result store read plan --json through
    # PlanResult.from_dict: a 3D grasp must come back whole, not as a TypeError.
    import json

    from mabgrasp.planning.output import plan_json
    from mabgrasp.planning.planner import plan
    from mabgrasp.planning.result import PlanResult

    r = plan(noisy_box, max_pulls=200, seed=1)
    d = json.loads(json.dumps(plan_json(noisy_box, r)))
    back = PlanResult.from_dict(d)
    assert back.grasp == r.grasp == noisy_box.grasp(r.best_arm)
    assert back.extra == {"schema": 2}
    assert {**back.to_dict(), "extra": {}} == r.to_dict()
    assert "candidates" not in d  # every requested candidate was sampled


def test_a_model_short_of_candidates_says_how_many(noisy_box):
    from mabgrasp.planning.output import candidate_counts

    assert noisy_box.requested_arms == noisy_box.n_arms
    short = build(box((0.04, 0.05, 0.07)), noisy_box.config)
    short._requested = short.n_arms + 7  # as if the sampler had run dry 7 short
    assert candidate_counts(short) == {
        "candidates": {"requested": short.n_arms + 7, "sampled": short.n_arms}
    }
