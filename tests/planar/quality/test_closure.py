import numpy as np
import pytest

from mabgrasp.planar.quality import antipodal, force_closure


def test_box_grasped_squarely_is_in_force_closure():
    c1, n1 = np.array([-1.0, 0.0]), np.array([-1.0, 0.0])
    c2, n2 = np.array([1.0, 0.0]), np.array([1.0, 0.0])
    assert force_closure(c1, n1, c2, n2, 0.5)
    assert antipodal(c1, n1, c2, n2, 0.5)
    assert not force_closure(c1, n1, c2, n2, 0.0)


def test_normals_40_degrees_off_fail_at_mu_half():
    a = np.deg2rad(40)
    n1 = np.array([-np.cos(a), np.sin(a)])
    n2 = np.array([np.cos(a), np.sin(a)])
    c1, c2 = np.array([-1.0, 0.0]), np.array([1.0, 0.0])
    assert not force_closure(c1, n1, c2, n2, 0.5)
    assert not antipodal(c1, n1, c2, n2, 0.5)
    # tan(40 deg) = 0.84: a higher friction closes it.
    assert force_closure(c1, n1, c2, n2, 0.9)


def test_wrench_and_antipodal_tests_agree_on_random_pairs():
    rng = np.random.default_rng(0)
    n = 20_000
    c1 = rng.normal(size=(n, 2))
    c2 = rng.normal(size=(n, 2))
    t1 = rng.uniform(0, 2 * np.pi, n)
    t2 = rng.uniform(0, 2 * np.pi, n)
    n1 = np.stack([np.cos(t1), np.sin(t1)], -1)
    n2 = np.stack([np.cos(t2), np.sin(t2)], -1)
    mu = rng.uniform(0, 1.5, n)
    # Drop boundary cases: either contact within 1e-6 rad of its cone edge.
    u = (c2 - c1) / np.linalg.norm(c2 - c1, axis=1, keepdims=True)
    half = np.arctan(mu)
    a1 = np.arccos(np.clip(np.abs(np.sum(n1 * u, 1)), -1, 1))
    a2 = np.arccos(np.clip(np.abs(np.sum(n2 * u, 1)), -1, 1))
    interior = (np.abs(a1 - half) > 1e-6) & (np.abs(a2 - half) > 1e-6)
    f = force_closure(c1, n1, c2, n2, mu)
    g = antipodal(c1, n1, c2, n2, mu)
    assert interior.sum() > 19_000
    assert 0.02 < f.mean() < 0.5  # both outcomes well represented
    assert np.array_equal(f[interior], g[interior])


def test_vectorised_shapes():
    c1 = np.zeros((3, 4, 2))
    c1[..., 0] = -1
    c2 = -c1
    n1 = np.zeros((3, 4, 2))
    n1[..., 0] = -1
    n2 = -n1
    out = force_closure(c1, n1, c2, n2, np.full((3, 4), 0.3))
    assert out.shape == (3, 4) and out.dtype == bool and out.all()
    with pytest.raises(ValueError, match="c1"):
        force_closure(np.zeros(3), n1, c2, n2, 0.3)
