"""The 3D shape field: sample statistics against the stated covariance, and
its variance small where the camera saw the surface, large where it did not."""

from __future__ import annotations

import numpy as np

from mabgrasp.mesh.config import MeshConfig
from mabgrasp.mesh.model import build

from .solids import box

N = 3000  # samples; the standard error of a variance estimate is sqrt(2 / N) = 2.6%


def _model():
    cfg = MeshConfig(
        grid=40, n_grasps=20, shape_noise=0.004, sensor_noise=0.0005, length_scale=0.012
    )
    return build(box((0.03, 0.04, 0.05)), cfg)


def test_sample_covariance_matches_the_stated_covariance():
    m = _model()
    f = m.shape_field
    s = m.sampler(21)
    y = s.shape_samples(np.arange(N)).reshape(N, -1).astype(np.float64)
    rng = np.random.default_rng(0)
    dims = np.array(f.shape)
    i = rng.integers(0, dims, size=(40, 3))
    # Partners one to three nodes away along random axes: correlations 0.2-0.9.
    j = np.clip(i + rng.integers(-3, 4, size=(40, 3)), 0, dims - 1)
    flat = lambda ix: np.ravel_multi_index(tuple(ix.T), tuple(dims))  # noqa: E731
    yi, yj = y[:, flat(i)], y[:, flat(j)]
    var_stated = f.covariance(i, i)
    cov_stated = f.covariance(i, j)
    var_hat = yi.var(axis=0)
    cov_hat = np.mean(yi * yj, axis=0) - yi.mean(0) * yj.mean(0)
    # Relative error of each variance within 4.5 standard errors (2.6% each).
    assert np.all(np.abs(var_hat / var_stated - 1) < 4.5 * np.sqrt(2 / N))
    # Covariances: SE of a sample covariance <= sqrt((s_i^2 s_j^2 + c^2) / N).
    se = np.sqrt((var_stated * f.covariance(j, j) + cov_stated**2) / N)
    assert np.all(np.abs(cov_hat - cov_stated) < 4.5 * se)
    # Means are zero (mean of the field is the mesh's SDF).
    assert np.all(np.abs(yi.mean(0)) < 4.5 * np.sqrt(var_stated / N))


def test_variance_small_where_observed_and_large_behind():
    m = _model()
    f = m.shape_field
    nodes = f.origin + f.cell * np.indices(f.shape).reshape(3, -1).T
    near_surface = np.abs(m.sdf(nodes)) < 0.5 * f.cell
    std = f.std.ravel()[near_surface]
    pts = nodes[near_surface]
    # The default camera sits at azimuth 45, elevation 30: +x +y +z faces are
    # seen, the -x -y -z ones are not.
    seen = (pts @ np.array([1.0, 1.0, 1.0])) > 0.02
    hidden = (pts @ np.array([1.0, 1.0, 1.0])) < -0.02
    deep = (pts @ np.array([1.0, 1.0, 1.0])) < -0.045  # around the far corner
    assert np.median(std[seen]) < 0.3 * m.config.shape_noise
    assert np.median(std[hidden]) > 0.6 * m.config.shape_noise
    assert np.median(std[hidden]) > 3 * np.median(std[seen])
    assert np.median(std[deep]) > 0.9 * m.config.shape_noise
    assert std.min() >= m.config.sensor_noise * (1 - 1e-9)


def test_zero_shape_noise_is_the_exact_mesh():
    m = build(box((0.03, 0.04, 0.05)), MeshConfig(grid=40, n_grasps=20, shape_noise=0.0))
    assert m.shape_field is None
    assert m.sampler(0).shape_block == 1
