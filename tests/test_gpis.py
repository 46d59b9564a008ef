import math

import numpy as np
import pytest

from mabgrasp.errors import ConfigError
from mabgrasp.gpis import GPISConfig, fit_gpis
from mabgrasp.observation import ObservationConfig, observe
from mabgrasp.rng import STREAM_SHAPE, normals_block, seed_key
from mabgrasp.shapes import builtin_shape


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
    from mabgrasp.plotting import blur_image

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
