"""The 3D grasp embedding reproduces its stated kernel and ignores the axis sign."""

from __future__ import annotations

import numpy as np

from mabgrasp.bandits.embedding import grasp_embedding


def test_embedding_kernel_is_the_stated_kernel():
    rng = np.random.default_rng(0)
    k = 50
    c = rng.normal(size=(k, 3)) * 0.02
    a = rng.normal(size=(k, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    p = np.cross(a, rng.normal(size=(k, 3)))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    lc, la, lp = 0.01, 0.2, 0.5
    e = grasp_embedding(c, a, p, l_center=lc, l_axis=la, l_approach=lp)
    got = np.exp(-0.5 * ((e[:, None] - e[None]) ** 2).sum(-1))
    sin2 = 1.0 - (a @ a.T) ** 2
    dc = ((c[:, None] - c[None]) ** 2).sum(-1)
    dp = ((p[:, None] - p[None]) ** 2).sum(-1)
    want = np.exp(-dc / (2 * lc**2) - sin2 / (2 * la**2) - dp / (2 * lp**2))
    np.testing.assert_allclose(got, want, atol=1e-12)
    # Reversing an axis is the same grasp.
    np.testing.assert_allclose(grasp_embedding(c, -a, p), grasp_embedding(c, a, p))
    assert np.linalg.eigvalsh(got).min() > -1e-9


def test_embedding_lists_are_the_dense_kernel_above_the_cut_off():
    from mabgrasp.bandits.embedding import embedding_lists

    rng = np.random.default_rng(0)
    e = 2.0 * rng.normal(size=(300, 4))
    lists = embedding_lists(e, 0.01)
    full = np.exp(-0.5 * ((e[:, None] - e[None]) ** 2).sum(-1))
    dense = np.zeros_like(full)
    for r in range(300):
        row = slice(lists.indptr[r], lists.indptr[r + 1])
        assert lists.indices[lists.indptr[r]] == r  # the arm itself first
        dense[r, lists.indices[row]] = lists.weights[row]
    # float32 weights: 1e-7 relative.
    np.testing.assert_allclose(dense, np.where(full >= 0.01, full, 0.0), atol=1e-6)
    assert 5 < lists.mean_degree() < 300  # neither empty nor dense


def test_3d_context_links_a_correlated_policy():
    from mabgrasp.bandits.context import PolicyContext
    from mabgrasp.bandits.registry import make_policy

    rng = np.random.default_rng(1)
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    e = grasp_embedding(rng.uniform(0, 0.02, (50, 3)), axes, np.tile([0.0, 0.0, 1.0], (50, 1)))
    pol = make_policy("thompson-corr")
    pol.prepare(PolicyContext(50, 1000, embedding=e))
    assert pol.correlated and pol.lists.mean_degree() > 1
    sub = PolicyContext(50, 1000, embedding=e).subset(np.arange(10))
    assert sub.embedding.shape == (10, 12)
