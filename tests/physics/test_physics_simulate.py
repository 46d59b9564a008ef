"""Trials of a planned grasp: draws from the plan's model, seeded, summarised."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mabgrasp.physics.config import TrialConfig
from mabgrasp.physics.simulate import trial_poses
from mabgrasp.planar.uncertainty import Uncertainty


@pytest.fixture(scope="module")
def box_problem():
    from mabgrasp.planning.planner import as_problem

    return as_problem("box", n_grasps=30, seed=3, grid_size=24)


def test_noise_free_draws_are_the_candidate_and_the_resting_pose(box_problem):
    quiet = Uncertainty(sigma_psi=0.0, sigma_y=0.0, sigma_mu=0.0, sigma_phi=0.0, sigma_t=0.0)
    problem = dataclasses.replace(box_problem, uncertainty=quiet)
    cfg = TrialConfig()
    (pose,) = trial_poses(problem, 7, 1, 0, cfg)
    c = cfg.cell_size
    cand = problem.candidates
    assert pose.grasp_xy == pytest.approx(tuple(cand.centers[7] * c))
    assert pose.grasp_yaw == pytest.approx(float(cand.angles[7]))
    assert pose.object_xy == pytest.approx(tuple(problem.com * c))
    assert pose.object_yaw == 0.0 and pose.mu == pytest.approx(quiet.mu_mean)


def test_draws_follow_the_plan_uncertainty_and_seed(box_problem):
    cfg = TrialConfig()
    a = trial_poses(box_problem, 2, 200, 0, cfg)
    assert a == trial_poses(box_problem, 2, 200, 0, cfg)
    assert a != trial_poses(box_problem, 2, 200, 1, cfg)
    yaw = np.array([p.object_yaw for p in a])
    # Object rotation ~ N(0, sigma_phi = 0.3 rad).
    assert np.std(yaw) == pytest.approx(box_problem.uncertainty.sigma_phi, rel=0.2)
    # Common random numbers: trial i of every arm shares the object's pose.
    b = trial_poses(box_problem, 5, 200, 0, cfg)
    assert [p.object_xy for p in a] == [p.object_xy for p in b]
    assert [p.grasp_yaw for p in a] != [p.grasp_yaw for p in b]


def test_same_seed_gives_the_same_trial_outcomes(box_problem):
    pytest.importorskip("mujoco")
    from mabgrasp.physics.simulate import simulate_grasp

    one = simulate_grasp(box_problem, 4, 4, seed=11)
    two = simulate_grasp(box_problem, 4, 4, seed=11)
    assert dataclasses.replace(one, wall_s=0.0) == dataclasses.replace(two, wall_s=0.0)
    assert one.trials == 4 and sum(one.reasons.values()) == 4
    assert one.engine.startswith("mujoco ")
    assert 0.0 <= one.ci_low <= one.rate <= one.ci_high <= 1.0
    assert one.params["lift_height"] == 0.10
    assert math.isclose(one.rate, one.successes / 4)
