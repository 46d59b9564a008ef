"""The reward kernel's uncertainty laws, read through ``perturbations`` (fixed seeds,
stated tolerances: 4 standard errors unless said)."""

import dataclasses

import numpy as np
import pytest

from mabgrasp.errors import ConfigError
from mabgrasp.planar.quality.reward import pack_reward_kernel, perturbations
from mabgrasp.planar.uncertainty import Uncertainty
from mabgrasp.rng import seed_key

N = 40_000


def _draws(problem, unc, *, crn=True, arms=None):
    prob = dataclasses.replace(problem, uncertainty=unc)
    kern = pack_reward_kernel(prob, seed_key(3), crn)
    arms = np.arange(N) % prob.n_arms if arms is None else arms
    return perturbations(kern, arms.astype(np.int64), (np.arange(N) // 7).astype(np.int64))


def test_uniform_friction_law(fish_problem):
    d = _draws(fish_problem, Uncertainty(friction="uniform", mu_low=0.5, mu_high=0.9))
    mu = d[:, 6]
    assert mu.min() >= 0.5 and mu.max() <= 0.9
    # Uniform on [0.5, 0.9]: mean 0.7, variance 0.4^2 / 12; deciles within 4 SE.
    se = 0.4 / np.sqrt(12 * N)
    assert abs(mu.mean() - 0.7) < 4 * se
    assert abs(mu.var() - 0.4**2 / 12) < 4 * 0.4**2 / 12 * np.sqrt(0.8 / N)
    counts = np.histogram(mu, bins=10, range=(0.5, 0.9))[0]
    assert np.all(np.abs(counts - N / 10) < 4 * np.sqrt(N * 0.1 * 0.9))
    # Drawn per (grasp, sample): two arms at the same pull get different mu.
    assert np.unique(np.round(mu[:7], 12)).size == 7


def test_truncated_normal_friction_is_nonnegative(fish_problem):
    """The law is N(0.1, 0.4) given mu >= 0 (rejection), not a clip at 0: a clip
    (``max(mu, 0)``) puts P(N < 0) = 0.40 of the draws at exactly 0 and fails
    both the zero count and the KS test (issue 26, item 8; checked by a
    temporary edit of ``_friction`` to clip)."""
    from scipy import stats

    mu = _draws(fish_problem, Uncertainty(mu_mean=0.1, sigma_mu=0.4))[:, 6]
    assert mu.min() >= 0.0
    assert np.count_nonzero(mu == 0.0) == 0
    law = stats.truncnorm((0.0 - 0.1) / 0.4, np.inf, loc=0.1, scale=0.4)
    # Fixed seed; p > 1e-3 means the law matches. Mean within 4 SE.
    assert stats.kstest(mu, law.cdf).pvalue > 1e-3
    assert abs(mu.mean() - law.mean()) < 4 * law.std() / np.sqrt(N)


def test_zero_approach_noise_gives_the_candidate_axes(fish_problem):
    d = _draws(fish_problem, Uncertainty(sigma_psi=0.0, sigma_y=0.0))
    arms = np.arange(N) % fish_problem.n_arms
    np.testing.assert_array_equal(d[:, 0], fish_problem.candidates.angles[arms])
    np.testing.assert_array_equal(d[:, 1:3], fish_problem.candidates.centers[arms])


def test_pose_covariance_gives_its_marginals_and_correlation(fish_problem):
    cov = ((2.0, 0.6, 0.0), (0.6, 1.0, 0.05), (0.0, 0.05, 0.03))
    # Independent sampling: a pose per (arm, pull), so N draws are independent.
    d = _draws(fish_problem, Uncertainty(pose_cov=cov), crn=False)
    est = np.cov(d[:, 3:6].T)
    want = np.array(cov)
    # Standard error of a covariance entry: sqrt((s_ii s_jj + s_ij^2) / N).
    se = np.sqrt((np.outer(np.diag(want), np.diag(want)) + want**2) / N)
    assert np.all(np.abs(est - want) < 4 * se), est
    assert np.all(np.abs(d[:, 3:6].mean(axis=0)) < 4 * np.sqrt(np.diag(want) / N))


def test_diagonal_pose_covariance_is_the_sigma_fields_exactly(fish_problem):
    a = _draws(fish_problem, Uncertainty(sigma_t=1.0, sigma_phi=0.2))
    b = _draws(fish_problem, Uncertainty(pose_cov=((1, 0, 0), (0, 1, 0), (0, 0, 0.04))))
    np.testing.assert_array_equal(a, b)


def test_pose_center_grid_rotates_about_the_workspace_centre(fish_problem):
    from mabgrasp.planar.quality.reward import pack_reward_kernel as pack

    grid = dataclasses.replace(fish_problem, uncertainty=Uncertainty(pose_center="grid"))
    k = pack(grid, seed_key(0), True)
    m = fish_problem.grid_size
    np.testing.assert_array_equal(k.com, [(m - 1) / 2, (m - 1) / 2])
    k_com = pack(fish_problem, seed_key(0), True)
    np.testing.assert_array_equal(k_com.com, fish_problem.com)


@pytest.mark.parametrize("kw", [
    {"friction": "laplace"}, {"mu_low": 0.9, "mu_high": 0.5}, {"mu_low": -0.1},
    {"pose_cov": ((1, 0, 0), (0, 1, 0), (0, 0, -0.1))},
    {"pose_cov": ((1, 2, 0), (2, 1, 0), (0, 0, 1))},
    {"pose_cov": ((1, 0.5, 0), (0, 1, 0), (0, 0, 1))}, {"pose_cov": ((1, 0), (0, 1))},
    {"pose_center": "tip"}, {"sigma_t": float("nan")}, {"sigma_y": True},
])
def test_bad_uncertainty_is_a_config_error(kw):
    with pytest.raises(ConfigError):
        Uncertainty(**kw)
