"""The experiment's pieces: Ferrari-Canny, the spread of candidates, ROC AUC, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mabgrasp.physics.baselines import epsilon_quality, nominal_choice
from mabgrasp.physics.experiment import pick_spread, roc_auc, scaled_noise
from mabgrasp.planar.quality.closure import force_closure
from mabgrasp.planar.uncertainty import Uncertainty


def test_epsilon_is_positive_exactly_where_the_planner_says_force_closure():
    rng = np.random.default_rng(5)
    n = 300
    ang = rng.uniform(0, 2 * math.pi, (n, 2))
    c1 = rng.uniform(-1, 1, (n, 2))
    c2 = rng.uniform(-1, 1, (n, 2))
    n1 = np.column_stack([np.cos(ang[:, 0]), np.sin(ang[:, 0])])
    n2 = np.column_stack([np.cos(ang[:, 1]), np.sin(ang[:, 1])])
    mu = rng.uniform(0.05, 1.0, n)
    fc = force_closure(c1, n1, c2, n2, mu)
    eps = np.array(
        [epsilon_quality(c1[i], n1[i], c2[i], n2[i], mu[i], np.zeros(2), 1.0) for i in range(n)]
    )
    assert fc.any() and (~fc).any()
    assert np.array_equal(eps > 0, fc)


def test_epsilon_grows_with_friction_for_an_antipodal_grasp():
    c1, c2 = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    n1, n2 = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    e = [epsilon_quality(c1, n1, c2, n2, mu, np.zeros(2), 1.0) for mu in (0.1, 0.5, 1.0)]
    assert 0 < e[0] < e[1] < e[2]
    assert epsilon_quality(c1, n1, c2, n2, 0.0, np.zeros(2), 1.0) == 0.0


def test_nominal_choice_is_a_force_closure_grasp_from_the_seed():
    eps = np.array([0.0, 0.2, 0.0, 0.1, 0.0])
    picks = {nominal_choice(eps, s) for s in range(30)}
    assert picks == {1, 3}
    assert nominal_choice(eps, 4) == nominal_choice(eps, 4)
    assert nominal_choice(np.zeros(3), 0) == 0


def test_spread_covers_the_range_of_p_f():
    p = np.linspace(0.0, 0.6, 601) ** 2
    arms = pick_spread(p, 7)
    assert len(set(arms.tolist())) == 7
    got = p[arms]
    assert got[0] == p.min() and got[-1] == p.max()
    assert np.allclose(got, np.linspace(p.min(), p.max(), 7), atol=2e-3)


def test_roc_auc():
    assert roc_auc(np.array([0.1, 0.2, 0.8, 0.9]), np.array([0, 0, 1, 1])) == 1.0
    assert roc_auc(np.array([0.9, 0.8, 0.2, 0.1]), np.array([0, 0, 1, 1])) == 0.0
    assert roc_auc(np.array([0.5, 0.5, 0.5, 0.5]), np.array([0, 1, 0, 1])) == 0.5
    # One positive outranks 2 of 3 negatives, the other all 3: 5 / 6.
    assert roc_auc(np.array([0.1, 0.4, 0.6, 0.5, 0.7]), np.array([0, 0, 0, 1, 1])) == pytest.approx(
        5 / 6
    )
    assert math.isnan(roc_auc(np.array([0.1, 0.2]), np.array([1, 1])))


def test_scaled_noise_multiplies_every_deviation():
    u = Uncertainty()
    v = scaled_noise(u, 2.0)
    for name in ("sigma_psi", "sigma_y", "sigma_mu", "sigma_phi", "sigma_t"):
        assert getattr(v, name) == pytest.approx(2 * getattr(u, name))
    assert v.mu_mean == u.mu_mean
    w = scaled_noise(Uncertainty(pose_cov=((1, 0, 0), (0, 1, 0), (0, 0, 0.03))), 2.0)
    assert np.allclose(w.pose_sqrt(), 2 * np.diag([1.0, 1.0, math.sqrt(0.03)]))
