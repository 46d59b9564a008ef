import math

import numpy as np
import pytest

from mabgrasp.errors import ConfigError
from mabgrasp.planar.gpis import GPISConfig, fit_gpis
from mabgrasp.planar.observation import ObservationConfig, observe
from mabgrasp.planar.shapes import builtin_shape
from mabgrasp.rng import STREAM_SHAPE, normals_block, seed_key


@pytest.fixture(scope="module")
def fitted():
    shape = builtin_shape("ellipse")
    cfg = ObservationConfig(noise_max=0.1, wedge_angle=math.pi / 4, dropout=0.05)
    obs = observe(shape, cfg, np.random.default_rng(3))
    return shape, obs, fit_gpis(obs)


def test_observation_maps(fitted):
    shape, obs, _ = fitted
    assert obs.occupancy.dtype == bool
    assert 0.6 < obs.occupancy.mean() < 0.95
    assert np.isnan(obs.sdf_obs[~obs.occupancy]).all()
    assert (obs.noise_var >= 0).all() and (obs.noise_var <= 0.1).all()
    resid = (obs.sdf_obs - shape.sdf)[obs.occupancy]
    # Noise variance is U(0, 0.1), so the mean variance is 0.05.
    assert abs(resid.var() - 0.05) < 0.01


def test_gpis_fits_observed_cells_and_is_unsure_in_the_wedge(fitted):
    shape, obs, g = fitted
    occ = obs.occupancy
    assert np.abs(g.mean - shape.sdf)[occ].mean() < 0.15
    assert g.var[occ].mean() < 0.1
    # Unobserved cells far from data keep most of the prior variance.
    assert g.var[~occ].max() > 1.0
    assert g.chol.shape == (1600, 1600)
    assert np.allclose(np.triu(g.chol, 1), 0)


def test_samples_have_the_posterior_covariance(fitted):
    _, _, g = fitted
    n = 4000
    z = normals_block(seed_key(11), STREAM_SHAPE, np.arange(n), 0, 1600)
    s = g.sample(z).reshape(n, -1)
    cov = g.chol @ g.chol.T
    # Check the marginal variance and one covariance on the most uncertain cells,
    # within 5 standard errors of a variance estimate (sqrt(2/n) relative).
    idx = np.argsort(-np.diag(cov))[:5]
    emp = np.var(s[:, idx], axis=0)
    assert np.all(np.abs(emp / np.diag(cov)[idx] - 1) < 5 * math.sqrt(2 / n))
    assert np.abs(s.mean(axis=0) - g.mean.ravel()).max() < 5 * math.sqrt(cov.diagonal().max() / n)


def test_blur_png_written(fitted, tmp_path):
    _, _, g = fitted
    p = g.save_blur(tmp_path / "sub" / "blur.png")
    assert p.stat().st_size > 1000
    from mabgrasp.planar.plotting import blur_image

    img = blur_image(g)
    assert img.shape == (320, 320) and 0 <= img.min() and img.max() <= 1
    assert img[160, 160] > 0.99 and img[0, 0] < 0.01


@pytest.mark.parametrize(
    "kwargs,name",
    [({"length_scale": 0}, "length_scale"), ({"signal_var": float("nan")}, "signal_var"),
     ({"prior": "square"}, "prior")],
)
def test_bad_gpis_config(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        GPISConfig(**kwargs)


def test_bad_observation_config():
    with pytest.raises(ConfigError, match="dropout"):
        ObservationConfig(dropout=1.0)
    with pytest.raises(ConfigError, match="noise_max"):
        ObservationConfig(noise_max=-1)


def _point_obs(values, points, var=0.01):
    from mabgrasp.planar.observation import Observation

    m = 12
    return Observation(occupancy=np.zeros((m, m), bool), noise_var=np.zeros((m, m)),
                       sdf_obs=np.full((m, m), np.nan), points=np.asarray(points, float),
                       values=np.asarray(values, float), point_var=np.full(len(values), var),
                       normals=np.zeros((len(values), 2)))


def test_truncation_clips_the_observed_values():
    pts = [[2.0, 3.0], [8.0, 8.0], [5.0, 1.0]]
    raw = _point_obs([-9.0, 7.5, 0.3], pts)
    clipped = _point_obs([-5.0, 5.0, 0.3], pts)
    cfg = GPISConfig(prior="zero", truncation=5.0, length_scale=2.0, signal_var=1.0)
    a = fit_gpis(raw, cfg)
    b = fit_gpis(clipped, GPISConfig(prior="zero", length_scale=2.0, signal_var=1.0))
    np.testing.assert_array_equal(a.mean, b.mean)
    c = fit_gpis(raw, GPISConfig(prior="zero", length_scale=2.0, signal_var=1.0))
    assert np.abs(c.mean - a.mean).max() > 1.0


def test_gradient_kernel_blocks_match_finite_differences():
    from mabgrasp.planar.gpis import _with_gradients, se_kernel

    rng = np.random.default_rng(0)
    x = rng.uniform(0, 6, size=(4, 2))
    grid = rng.uniform(0, 6, size=(5, 2))
    ell, sv, h = 1.7, 0.8, 1e-5
    noise = np.zeros(4)
    k_ao, big = _with_gradients(grid, x, se_kernel(grid, x, ell, sv), se_kernel(x, x, ell, sv),
                                noise, ell, sv)
    for e in range(2):
        d = np.zeros(2)
        d[e] = h
        fd = (se_kernel(grid, x + d, ell, sv) - se_kernel(grid, x - d, ell, sv)) / (2 * h)
        np.testing.assert_allclose(k_ao[:, 4 * (e + 1):4 * (e + 2)], fd, atol=1e-7)
        for dd in range(2):
            d2 = np.zeros(2)
            d2[dd] = h
            fd2 = (se_kernel(x + d2, x + d, ell, sv) - se_kernel(x + d2, x - d, ell, sv)
                   - se_kernel(x - d2, x + d, ell, sv) + se_kernel(x - d2, x - d, ell, sv)) / (
                       4 * h * h)
            np.testing.assert_allclose(big[4 * (dd + 1):4 * (dd + 2), 4 * (e + 1):4 * (e + 2)],
                                       fd2, atol=1e-4)


def test_gradient_observations_tilt_the_mean():
    # One point at SDF 0 with gradient +x: the mean rises along +x through it.
    obs = _point_obs([0.0], [[6.0, 6.0]], var=1e-4)
    obs.normals[:] = [[1.0, 0.0]]
    g = fit_gpis(obs, GPISConfig(prior="zero", gradients=True, length_scale=2.0,
                                 signal_var=1.0))
    assert g.mean[6, 7] > 0.5 and g.mean[6, 5] < -0.5
    flat = fit_gpis(obs, GPISConfig(prior="zero", length_scale=2.0, signal_var=1.0))
    assert abs(flat.mean[6, 7]) < 1e-3


def test_clipped_values_observe_a_flat_gradient():
    # A clipped value's gradient observation is 0, so the mean stays flat there.
    obs = _point_obs([9.0], [[6.0, 6.0]], var=1e-4)
    obs.normals[:] = [[1.0, 0.0]]
    cfg = dict(prior="zero", gradients=True, length_scale=2.0, signal_var=1.0)
    flat = fit_gpis(obs, GPISConfig(truncation=5.0, **cfg))
    assert abs(flat.mean[6, 7] - flat.mean[6, 5]) < 1e-6
    tilted = fit_gpis(obs, GPISConfig(**cfg))
    assert tilted.mean[6, 7] - tilted.mean[6, 5] > 0.5


@pytest.mark.parametrize("kwargs", [{"truncation": 0.0}, {"truncation": "5"},
                                    {"gradients": True}, {"gradients": 1, "prior": "zero"}])
def test_bad_truncation_and_gradient_options(kwargs):
    with pytest.raises(ConfigError):
        GPISConfig(**kwargs)
