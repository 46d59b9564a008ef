"""Exact checks of the jaw-contact kernels (``mabgrasp/planar/quality/contacts.py``),
written against the mutants that survived the mutation driver (issue 26).

On grids sampled from a piecewise-linear signed distance with its kinks on
the nodes, the bilinear interpolant is the distance itself, so crossings,
contacts and normals have closed forms. Where it is not (a disk), the
crossing is checked against a root of the interpolant found by SciPy's
``brentq`` on an interpolant written here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from mabgrasp.planar.quality import contacts as ct

M = 32


def _grid(f) -> np.ndarray:
    y, x = np.mgrid[0:M, 0:M].astype(float)
    return f(x, y)


def _slab(x, y):
    """Inside (negative) for 10 < x < 20; kink on the node column x = 15."""
    return np.maximum(10.0 - x, x - 20.0)


def _bilinear_ref(g, x, y):
    x = min(max(x, 0.0), M - 1.0)
    y = min(max(y, 0.0), M - 1.0)
    i, j = min(int(x), M - 2), min(int(y), M - 2)
    fx, fy = x - i, y - j
    return (1 - fy) * ((1 - fx) * g[j, i] + fx * g[j, i + 1]) + fy * (
        (1 - fx) * g[j + 1, i] + fx * g[j + 1, i + 1]
    )


def test_bilinear_is_exact_on_a_plane_and_on_the_nodes():
    g = _grid(lambda x, y: 0.5 + 2.0 * x - 3.0 * y)
    for x, y in [(0.0, 0.0), (3.25, 4.5), (M - 1.0, M - 1.0), (7.9, 0.1), (30.5, 30.99)]:
        assert ct.bilinear(g, x, y) == pytest.approx(0.5 + 2 * x - 3 * y, abs=1e-11)
    c = _grid(lambda x, y: x**2 + 0.5 * y**3)
    for x, y in [(0, 0), (M - 1, M - 1), (M - 1, 0), (0, M - 1), (5, 17)]:
        assert ct.bilinear(c, float(x), float(y)) == c[y, x]
    # Off the nodes on a curved grid, the written-out interpolant.
    rng = np.random.default_rng(31)
    for x, y in rng.uniform(-2, M + 1, size=(50, 2)):
        assert ct.bilinear(c, x, y) == pytest.approx(_bilinear_ref(c, x, y), rel=1e-12)


def test_bilinear_clamps_to_the_grid():
    g = _grid(lambda x, y: 0.5 + 2.0 * x - 3.0 * y)
    v = lambda x, y: 0.5 + 2.0 * x - 3.0 * y  # noqa: E731
    assert ct.bilinear(g, -2.0, 3.0) == pytest.approx(v(0.0, 3.0), abs=1e-11)
    assert ct.bilinear(g, M + 1.5, 3.0) == pytest.approx(v(M - 1.0, 3.0), abs=1e-11)
    assert ct.bilinear(g, 4.0, -0.5) == pytest.approx(v(4.0, 0.0), abs=1e-11)
    assert ct.bilinear(g, 4.0, M + 3.0) == pytest.approx(v(4.0, M - 1.0), abs=1e-11)


def test_box_interval_cases():
    hi = M - 1.0
    assert ct._box_interval(2.0, 0.0, 1.0, 0.0, hi) == (0.0, hi - 2.0)
    assert ct._box_interval(2.0, hi, 1.0, 0.0, hi) == (0.0, hi - 2.0)
    assert ct._box_interval(2.0, -0.1, 1.0, 0.0, hi) == (1.0, 0.0)
    assert ct._box_interval(2.0, hi + 0.1, 1.0, 0.0, hi) == (1.0, 0.0)
    assert ct._box_interval(-1.0, 3.0, 0.0, 1.0, hi) == (1.0, 0.0)
    assert ct._box_interval(-2.0, 3.0, 1.0, 0.0, hi) == (2.0, hi + 2.0)
    assert ct._box_interval(hi + 2.0, 3.0, -1.0, 0.0, hi) == (2.0, hi + 2.0)
    assert ct._box_interval(3.0, -2.0, 0.0, 1.0, hi) == (2.0, hi + 2.0)
    assert ct._box_interval(3.0, 5.0, 0.0, -1.0, hi) == (0.0, 5.0)
    t0, t1 = ct._box_interval(-1.0, -1.0, 1.0, 1.0, hi)
    assert (t0, t1) == pytest.approx((1.0, hi + 1.0))
    t0, t1 = ct._box_interval(2.0, -1.0, 1.0, 1e-15, hi)
    assert t0 == pytest.approx(1e15) and t1 == pytest.approx(hi - 2.0)


@pytest.mark.parametrize("step", [0.5, 0.3, 2.0])
def test_march_finds_a_plane_crossing_exactly(step):
    a, b, c = 0.8, -0.6, -8.0  # g = a x + b y + c, a unit gradient
    g = _grid(lambda x, y: a * x + b * y + c)
    rng = np.random.default_rng(32)
    hits = 0
    for _ in range(80):
        sx, sy = rng.uniform(-5, M + 5, 2)
        th = rng.uniform(0, 2 * np.pi)
        dx, dy = math.cos(th), math.sin(th)
        t0, t1 = ct._box_interval(sx, sy, dx, dy, M - 1.0)
        got = ct.march(g, sx, sy, dx, dy, step)
        if t1 <= t0:
            assert got == -1.0
            continue
        # The first t in [t0, t1] with g <= 0 (the plane is linear along the ray).
        v0 = a * (sx + t0 * dx) + b * (sy + t0 * dy) + c
        slope = a * dx + b * dy
        if v0 <= 0:
            ref = t0
        elif slope < 0 and t0 - v0 / slope <= t1:
            ref = t0 - v0 / slope
        else:
            ref = -1.0
        hits += ref > t0
        assert got == pytest.approx(ref, abs=1e-9), (sx, sy, th)
    assert hits >= 8


def test_march_on_a_disk_finds_the_interpolants_first_crossing():
    g = _grid(lambda x, y: np.hypot(x - 15.3, y - 16.1) - 7.7)
    rng = np.random.default_rng(33)
    for _ in range(30):
        th = rng.uniform(0, 2 * np.pi)
        dx, dy = math.cos(th), math.sin(th)
        off = rng.uniform(-4, 4)
        sx, sy = 15.3 - 14 * dx - off * dy, 16.1 - 14 * dy + off * dx
        got = ct.march(g, sx, sy, dx, dy, 0.5)
        h = lambda t, sx=sx, sy=sy, dx=dx, dy=dy: _bilinear_ref(g, sx + t * dx, sy + t * dy)  # noqa: E731
        ts = np.arange(0.0, 30.0, 0.01)
        vals = np.array([h(t) for t in ts])
        first = np.flatnonzero(vals <= 0)
        k = first[0]
        ref = brentq(h, ts[k - 1], ts[k], xtol=1e-13)
        # Four bisections of a half-cell step leave 1/32 cell; the secant within it
        # is good to well under 1e-3 cell on this smooth a distance.
        assert got == pytest.approx(ref, abs=1e-3)
        assert h(got) == pytest.approx(0.0, abs=2e-3)


def test_march_returns_its_entry_when_it_starts_inside_and_minus_one_when_it_misses():
    g = _grid(_slab)
    assert ct.march(g, 12.0, 5.0, 1.0, 0.0, 0.5) == 0.0
    assert ct.march(g, 10.0, 5.0, 1.0, 0.0, 0.5) == 0.0, "g = 0 counts as inside"
    assert ct.march(g, -4.0, 5.0, 1.0, 0.0, 0.5) == pytest.approx(14.0, abs=1e-12)
    assert ct.march(g, 5.0, 5.0, 0.0, 1.0, 0.5) == -1.0, "along the slab, outside it"
    assert ct.march(g, 25.0, 5.0, 1.0, 0.0, 0.5) == -1.0, "away from it"
    assert ct.march(g, 5.0, -3.0, 1.0, 0.0, 0.5) == -1.0, "never enters the grid"
    # A crossing exactly at the end of a step, and one a hair before the grid's edge.
    assert ct.march(g, 9.0, 5.0, 1.0, 0.0, 0.5) == pytest.approx(1.0, abs=1e-12)
    g2 = _grid(lambda x, y: (M - 1.2) - x)
    assert ct.march(g2, 1.0, 3.0, 1.0, 0.0, 0.5) == pytest.approx(M - 2.2, abs=1e-12)


def test_outward_normal_is_the_gradient_direction():
    g = _grid(lambda x, y: 0.6 * x - 0.8 * y + 1.0)
    nx, ny, ok = ct.outward_normal(g, 7.3, 9.1)
    assert ok and (nx, ny) == pytest.approx((0.6, -0.8), abs=1e-12)
    g = _grid(lambda x, y: 3.0 * x + 4.0 * y)
    nx, ny, ok = ct.outward_normal(g, 4.0, 4.0)
    assert ok and (nx, ny) == pytest.approx((0.6, 0.8), abs=1e-12)
    # A flat field has no normal.
    assert ct.outward_normal(np.full((M, M), 2.0), 5.0, 5.0) == (0.0, 0.0, False)
    # On the slab's faces the central difference straddles no kink.
    s = _grid(_slab)
    assert ct.outward_normal(s, 10.0, 5.0)[:2] == pytest.approx((-1.0, 0.0), abs=1e-12)
    assert ct.outward_normal(s, 20.0, 5.0)[:2] == pytest.approx((1.0, 0.0), abs=1e-12)
    # A tiny gradient is still a direction (1e-12 is the threshold).
    t = _grid(lambda x, y: 1e-9 * y)
    assert ct.outward_normal(t, 5.0, 5.0) == pytest.approx((0.0, 1.0, True), abs=1e-6)


@pytest.mark.parametrize("deg", [0.0, 30.0, -50.0, 180.0])
def test_grasp_contacts_on_a_slab_have_closed_forms(deg):
    g = _grid(_slab)
    ang = math.radians(deg)
    cx, cy = 15.0, 16.0
    r = ct.grasp_contacts(g, cx, cy, ang, 12.0, 0.5)
    assert r[0]
    dx, dy = math.cos(ang), math.sin(ang)
    half = 5.0 / abs(dx)
    # Jaw 1 comes from centre - radius d along +d and meets the face nearer it.
    sgn = 1.0 if dx > 0 else -1.0
    c1 = (cx - half * dx, cy - half * dy)
    c2 = (cx + half * dx, cy + half * dy)
    assert r[1:3] == pytest.approx(c1, abs=1e-9)
    assert r[5:7] == pytest.approx(c2, abs=1e-9)
    assert r[3:5] == pytest.approx((-sgn, 0.0), abs=1e-9)
    assert r[7:9] == pytest.approx((sgn, 0.0), abs=1e-9)


def test_grasp_contacts_from_inside_and_misses():
    g = _grid(_slab)
    # Both jaws start inside: contacts at the starts (t = 0 is a contact).
    r = ct.grasp_contacts(g, 15.0, 16.0, 0.0, 3.0, 0.5)
    assert r[0] and r[1:3] == pytest.approx((12.0, 16.0)) and r[5:7] == pytest.approx((18.0, 16.0))
    assert r[3:5] == pytest.approx((-1.0, 0.0)) and r[7:9] == pytest.approx((1.0, 0.0))
    # The axis runs beside the slab: no contact, all zeros.
    miss = ct.grasp_contacts(g, 5.0, 16.0, math.pi / 2, 10.0, 0.5)
    assert miss == (False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    # A contact whose normal is undefined (flat inside) is not ok.
    flat = np.full((M, M), -1.0)
    flat[:, :4] = 1.0
    r = ct.grasp_contacts(flat, 16.0, 16.0, 0.0, 14.0, 0.5)
    assert not r[0] and r[1:3] == pytest.approx((3.5, 16.0), abs=1e-9)
    assert r[3:5] == pytest.approx((-1.0, 0.0)) and r[5:7] == pytest.approx((30.0, 16.0))


def test_contacts_batch_is_grasp_contacts_per_entry():
    grids = np.stack([_grid(_slab), _grid(lambda x, y: np.hypot(x - 15.5, y - 16.0) - 6.0)])
    rng = np.random.default_rng(34)
    n = 12
    slots = rng.integers(0, 2, n).astype(np.int64)
    centers = rng.uniform(12, 19, (n, 2))
    angles = rng.uniform(0, np.pi, n)
    ok, c1, n1, c2, n2 = ct.contacts_batch(grids, slots, centers, angles, 13.0, 0.5)
    assert ok.shape == (n,) and c1.shape == n1.shape == c2.shape == n2.shape == (n, 2)
    for e in range(n):
        r = ct.grasp_contacts(grids[slots[e]], centers[e, 0], centers[e, 1], angles[e], 13.0, 0.5)
        assert ok[e] == r[0]
        np.testing.assert_array_equal(np.r_[c1[e], n1[e], c2[e], n2[e]], r[1:])
    assert ok.any()
