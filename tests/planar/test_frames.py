"""Grasps in the input image's frame: the workspace map, its inverse, and schema 2."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from mabgrasp.cli.main import main
from mabgrasp.errors import ConfigError
from mabgrasp.planar.frames import grasp_in_image, scaled
from mabgrasp.planar.quality.contacts import MARCH_STEP, contacts_batch
from mabgrasp.planar.quality.geometry import grasp_contacts
from mabgrasp.planar.shapes import ImageFrame, load_shape
from mabgrasp.planning.output import plan_json
from mabgrasp.planning.planner import PlanResult

# A 120 x 60 px rectangle, off-centre, in a 400 x 300 image: pixels
# x0 <= col < x1, y0 <= row < y1, so its edges are at x0, x1, y0, y1.
X0, X1, Y0, Y1 = 210, 330, 50, 110


@pytest.fixture(scope="module")
def rect_png(tmp_path_factory):
    img = np.zeros((300, 400), np.uint8)
    img[Y0:Y1, X0:X1] = 255
    path = tmp_path_factory.mktemp("rect") / "rect.png"
    cv2.imwrite(str(path), img)
    return path


def _edge_distance(p) -> float:
    """Distance from ``p`` to the rectangle's boundary."""
    x, y = p
    dx = max(X0 - x, 0.0, x - X1)
    dy = max(Y0 - y, 0.0, y - Y1)
    if dx > 0 or dy > 0:
        return math.hypot(dx, dy)
    return min(x - X0, X1 - x, y - Y0, Y1 - y)


def test_frame_round_trip_and_true_edges(rect_png):
    shape = load_shape(rect_png, grid_size=40)
    f = shape.frame
    assert (f.width, f.height) == (400, 300)
    pts = np.random.default_rng(0).uniform(-5, 45, size=(50, 2))
    np.testing.assert_allclose(f.to_grid(f.to_image(pts)), pts, atol=1e-12)
    # The centre of mass of the rectangle maps to the workspace centre.
    np.testing.assert_allclose(f.to_image([f.centre, f.centre]),
                               [(X0 + X1) / 2, (Y0 + Y1) / 2], atol=1e-9)
    # The true SDF's zero crossing along the middle row lands on the left and
    # right edges in pixels (the resampling is linear, so within a pixel).
    row = int(round(f.to_grid([0, (Y0 + Y1) / 2])[1]))
    sdf = shape.sdf[row]
    xs = np.arange(sdf.size, dtype=float)
    inside = np.flatnonzero(sdf < 0)
    i, j = inside[0], inside[-1]
    left = xs[i - 1] + sdf[i - 1] / (sdf[i - 1] - sdf[i])
    right = xs[j] + sdf[j] / (sdf[j] - sdf[j + 1])
    px = f.to_image(np.array([[left, row], [right, row]]))[:, 0]
    assert abs(px[0] - X0) < 1.0 and abs(px[1] - X1) < 1.0


def test_planned_rectangle_grasp_in_pixels(rect_png, capsys):
    # The acceptance target: contacts on the edges within 1.5 px, width within 2 px.
    assert main(["plan", str(rect_png), "--json", "--top", "3", "--pixel-size", "0.0005"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["schema"] == 2
    pix = d["pixel"]
    c1, c2 = pix["contacts"]
    for c in (c1, c2):
        assert _edge_distance(c) <= 1.5, (c, _edge_distance(c))
    vertical = abs(c1[0] - c2[0]) < abs(c1[1] - c2[1])
    side = (Y1 - Y0) if vertical else (X1 - X0)
    assert abs(pix["width"] - side) <= 2.0, (pix["width"], side)
    np.testing.assert_allclose(pix["center"], np.mean([c1, c2], axis=0))
    assert abs(math.hypot(c2[0] - c1[0], c2[1] - c1[1]) - pix["width"]) < 1e-9
    assert 0.0 <= pix["angle_rad"] < math.pi
    metric = d["metric"]
    np.testing.assert_allclose(metric["contacts"], np.asarray(pix["contacts"]) * 0.0005)
    assert metric["width"] == pytest.approx(pix["width"] * 0.0005)
    top = d["top"]
    assert len(top) == 3 and top[0]["arm"] == d["best_arm"]
    means = [t["p_f"] for t in top]
    assert means == sorted(means, reverse=True)
    for t in top:
        assert t["ci_low"] <= t["p_f"] <= t["ci_high"] and t["pulls"] >= 1
        assert set(t["pixel"]) == {"j1", "j2", "contacts", "center", "angle_rad", "width"}
    # The job client reads schema 2 back; the additions ride in extra.
    r = PlanResult.from_dict({k: v for k, v in d.items() if k != "shape"})
    assert r.best_arm == d["best_arm"] and r.extra["pixel"] == pix


def test_numpy_contacts_match_the_kernel(fish_problem):
    cand = fish_problem.candidates
    g = fish_problem.gpis.mean.astype(np.float64)
    n = len(cand)
    ok, c1, n1, c2, n2 = contacts_batch(g[None], np.zeros(n, np.int64), cand.centers,
                                        cand.angles, cand.start_radius, MARCH_STEP)
    for k in range(n):
        o, a, na, b, nb = grasp_contacts(g, cand.centers[k], cand.angles[k], cand.start_radius)
        assert o == ok[k]
        if o:
            np.testing.assert_allclose(np.concatenate([a, na, b, nb]),
                                       np.concatenate([c1[k], n1[k], c2[k], n2[k]]), atol=1e-9)


def test_grasp_in_image_maps_every_point():
    f = ImageFrame(origin=(100.0, 50.0), centre=19.5, scale=2.0, width=300, height=200)
    g = {"j1": [0.0, 19.5], "j2": [39.0, 19.5], "contacts": [[10.0, 19.5], [29.0, 19.5]]}
    pix = grasp_in_image(g, 0.0, f)
    assert pix["j1"] == [61.0, 50.0] and pix["j2"] == [139.0, 50.0]
    assert pix["contacts"] == [[81.0, 50.0], [119.0, 50.0]]
    assert pix["center"] == [100.0, 50.0] and pix["width"] == 38.0
    m = scaled(pix, 0.01)
    assert m["width"] == pytest.approx(0.38) and m["angle_rad"] == 0.0
    none = grasp_in_image({**g, "contacts": None}, 3.5, f)
    assert none["width"] is None and none["contacts"] is None
    assert none["angle_rad"] == pytest.approx(3.5 - math.pi)


def test_bad_pixel_size_and_top(fish_problem):
    sampler_result = PlanResult(best_arm=0, p_f=0.5, ci_low=0.1, ci_high=0.9, pulls=0,
                                wall_s=0, decision_s=0, sampling_s=0, policy="x", seed=0,
                                stop_reason="budget",
                                grasp=fish_problem.grasp(0))
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(ConfigError, match="pixel_size"):
            plan_json(fish_problem, sampler_result, pixel_size=bad)
    with pytest.raises(ConfigError, match="posterior"):
        plan_json(fish_problem, sampler_result, top=3)


def test_standardised_shape_keeps_the_pixel_frame(rect_png, capsys):
    # 'original' turns the shape onto its principal axes and rescales it; the
    # frame composes that map, so the grasp still lands on the rectangle's edges
    # (tolerance 2 px: the standardisation resamples and blurs the SDF by 1 cell).
    from mabgrasp.config.presets import get_protocol
    from mabgrasp.planar.standardise import standardise

    proto = get_protocol("original")
    shape = standardise(load_shape(rect_png, grid_size=40), proto.shape)
    f = shape.frame
    pts = np.random.default_rng(1).uniform(-5, 45, size=(50, 2))
    np.testing.assert_allclose(f.to_grid(f.to_image(pts)), pts, atol=1e-9)
    # The rectangle is wider than tall: its major axis, now vertical in the grid,
    # is horizontal in the image.
    r = np.asarray(f.rotation)
    assert abs(abs((r @ [0.0, 1.0])[0]) - 1.0) < 1e-6
    assert main(["plan", str(rect_png), "--protocol", "original", "--json", "--grasps", "300",
                 "--max-pulls", "3000", "--no-progress"]) == 0
    pix = json.loads(capsys.readouterr().out)["pixel"]
    for c in pix["contacts"]:
        assert _edge_distance(c) <= 2.0, (c, _edge_distance(c))
