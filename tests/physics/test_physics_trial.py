"""Lift-and-shake trials in MuJoCo: the four physical cases of issue 24."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from mabgrasp.physics.config import TrialConfig  # noqa: E402
from mabgrasp.physics.scene import build_scene, prism_geometry  # noqa: E402
from mabgrasp.physics.trial import TrialPose, run_trial  # noqa: E402

BOX = [np.array([[-0.02, -0.01], [0.02, -0.01], [0.02, 0.01], [-0.02, 0.01]])]
_T = np.linspace(0.0, 2.0 * math.pi, 32, endpoint=False)
DISC = [np.column_stack([0.02 * np.cos(_T), 0.02 * np.sin(_T)])]


@pytest.fixture(scope="module")
def box_scene():
    return build_scene(prism_geometry(BOX, 0.03))


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_box_grasped_across_its_faces_holds(box_scene, yaw):
    out, _ = run_trial(box_scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), yaw, 0.5))
    assert out.success and out.reason == "held"
    assert out.lifted == pytest.approx(0.10, abs=0.01)
    # The pads opened just past the face-to-face width (4 or 2 cm), not fully.
    assert out.opening < (0.05 if yaw == 0.0 else 0.03)


def test_axis_that_misses_the_object_fails(box_scene):
    # Centred 5 cm beside the box, the pads close on air.
    out, _ = run_trial(box_scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.05), 0.0, 0.5))
    assert not out.success and out.reason == "missed"
    assert out.lifted < 0.01


def test_frictionless_disc_slips_out_on_lift():
    scene = build_scene(prism_geometry(DISC, 0.03))
    held, _ = run_trial(scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.5))
    slip, _ = run_trial(scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.0))
    assert held.success  # the same grasp with friction holds
    assert not slip.success and slip.reason == "dropped" and slip.lifted < 0.01


def test_object_wider_than_the_opening_fails_before_simulating():
    scene = build_scene(prism_geometry(BOX, 0.03), TrialConfig(max_opening=0.03))
    out, _ = run_trial(scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.5))
    assert out.reason == "too_wide" and out.sim_time == 0.0


def test_exploding_trial_is_a_failure_with_its_reason():
    # A 1e9 N servo on a 24 g box: MuJoCo's accelerations blow up.
    scene = build_scene(prism_geometry(BOX, 0.03), TrialConfig(grip_force=1e9))
    out, _ = run_trial(scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.5))
    assert not out.success and out.reason == "unstable"


def test_trials_do_not_depend_on_order(box_scene):
    a = TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.5)
    b = TrialPose((0.0, 0.0), 0.2, (0.0, 0.05), 1.0, 0.1)
    first, frames_a = run_trial(box_scene, a, record_every=50)
    run_trial(box_scene, b)
    again, frames_b = run_trial(box_scene, a, record_every=50)
    assert first == again
    assert all(np.array_equal(x[2], y[2]) for x, y in zip(frames_a, frames_b, strict=True))


def test_wedge_squirts_out_exactly_when_the_friction_cone_is_too_narrow():
    # Sides 18.4 deg off the pads' faces: force closure needs atan(mu) > 18.4 deg,
    # i.e. mu > 0.33 (Nguyen 1988); the pinch pushes the wedge out below that.
    wedge = [np.array([[-0.02, -0.03], [0.02, -0.03], [0.0, 0.03]])]
    scene = build_scene(prism_geometry(wedge, 0.03))
    slips, _ = run_trial(scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.2))
    holds, _ = run_trial(scene, TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, 0.5))
    assert slips.reason == "squeezed_out" and not slips.success
    assert holds.success


def test_trial_messages_are_checked():
    from mabgrasp.errors import ConfigError
    from mabgrasp.physics.trial import TrialOutcome

    with pytest.raises(ConfigError, match="mu"):
        TrialPose((0.0, 0.0), 0.0, (0.0, 0.0), 0.0, -0.1)
    with pytest.raises(ConfigError, match="grasp_xy"):
        TrialPose((0.0, 0.0), 0.0, (math.nan, 0.0), 0.0, 0.5)
    with pytest.raises(ConfigError, match="reason"):
        TrialOutcome(True, "dropped", 0.01, 1.0, 0.0)
    with pytest.raises(ConfigError, match="pad_height"):
        TrialConfig(thickness=0.01)
