"""Force closure of two soft contacts against an independent hull test."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from mabgrasp.mesh.closure import fc_lp, fc_nguyen, positive_span

MU, FACETS, TORSION = 0.5, 8, 0.005


def _wrenches(x1, n1, x2, n2, mu, facets, torsion):
    """The generators of the documented soft-finger model, written here again:
    facets with the first tangent along the contact line, torques about the
    contacts' midpoint scaled by half their distance."""
    r = 0.5 * (x1 + x2)
    rho = 0.5 * np.linalg.norm(x2 - x1)
    cols = []
    for x, n, v in ((x1, n1, x2 - x1), (x2, n2, x1 - x2)):
        t1 = v - (v @ n) * n
        t1 /= np.linalg.norm(t1) if np.linalg.norm(t1) > 1e-9 else 1.0
        t2 = np.cross(n, t1)
        arm = (x - r) / rho
        for th in 2 * np.pi * np.arange(facets) / facets:
            f = n + mu * (np.cos(th) * t1 + np.sin(th) * t2)
            cols.append(np.r_[f, np.cross(arm, f)])
        for s in (1.0, -1.0):
            cols.append(np.r_[n, np.cross(arm, n) + s * mu * torsion / rho * n])
    return np.array(cols)


def _hull_reference(w):
    """Origin strictly inside the convex hull: every facet's offset negative;
    a flat hull (rank < 6) cannot contain it. Returns (closed, margin)."""
    try:
        hull = ConvexHull(w)
    except QhullError:
        return False, 0.0
    offsets = hull.equations[:, -1]  # n.x + d <= 0 inside, at the origin: d
    return bool((offsets < 0).all()), float(-offsets.max())


def _random_pair(rng, spread):
    x1 = rng.normal(size=3) * 0.02
    x2 = x1 + rng.normal(size=3) * 0.03
    v = (x2 - x1) / np.linalg.norm(x2 - x1)
    n1 = v + spread * rng.normal(size=3)
    n2 = -v + spread * rng.normal(size=3)
    return x1, n1 / np.linalg.norm(n1), x2, n2 / np.linalg.norm(n2)


def test_lp_matches_hull_on_random_pairs():
    rng = np.random.default_rng(11)
    agree = closed = checked = 0
    for _ in range(400):
        x1, n1, x2, n2 = _random_pair(rng, spread=rng.uniform(0.1, 1.0))
        ref, margin = _hull_reference(_wrenches(x1, n1, x2, n2, MU, FACETS, TORSION))
        if 0 < margin < 1e-6:
            continue  # on the boundary to Qhull's precision: either reading is right
        got = fc_lp(x1, n1, x2, n2, MU, FACETS, TORSION)
        agree += got == ref
        closed += ref
        checked += 1
    assert agree == checked, (agree, checked)
    assert 0.2 * checked < closed < 0.8 * checked  # both outcomes well represented


def test_nguyen_agrees_away_from_the_cone_boundary():
    rng = np.random.default_rng(12)
    half = math.atan(MU)
    for _ in range(300):
        x1, n1, x2, n2 = _random_pair(rng, spread=rng.uniform(0.1, 1.0))
        v = (x2 - x1) / np.linalg.norm(x2 - x1)
        a1, a2 = np.arccos(np.clip(n1 @ v, -1, 1)), np.arccos(np.clip(-n2 @ v, -1, 1))
        # The inscribed 8-facet cone is within cos(pi/8) of the circular one.
        if abs(max(a1, a2) - half) < 0.1:
            continue
        assert fc_nguyen(x1, n1, x2, n2, MU) == fc_lp(x1, n1, x2, n2, MU, FACETS, TORSION)


def test_antipodal_closes_and_frictionless_or_off_axis_do_not():
    x1, x2 = np.array([-0.02, 0.0, 0.0]), np.array([0.02, 0.0, 0.0])
    n1, n2 = np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    assert fc_lp(x1, n1, x2, n2, 0.5, 8, 0.005)
    assert not fc_lp(x1, n1, x2, n2, 0.0, 8, 0.005)
    # Normals at 45 degrees to the line: outside a mu = 0.5 cone (26.6 deg).
    d = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    assert not fc_lp(x1, d, x2, -d, 0.5, 8, 0.005)
    assert fc_lp(x1, d, x2, -d, 1.2, 8, 0.005)


def test_positive_span_needs_full_rank():
    # A strictly positive dependence in a 5D subspace is not force closure.
    rng = np.random.default_rng(13)
    w = rng.normal(size=(6, 12))
    w[5] = 0.0
    w[:, -1] = -w[:, :-1].sum(axis=1)
    assert not positive_span(w)
    w = np.hstack([np.eye(6), -np.eye(6)])
    assert positive_span(w)
