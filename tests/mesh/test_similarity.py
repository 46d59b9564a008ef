"""The 3D grasp embedding reproduces its stated kernel and ignores the axis sign."""

from __future__ import annotations

import numpy as np

from mabgrasp.mesh.similarity import grasp_embedding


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
