"""Exact checks of the 3D force closure (``mabgrasp/mesh/closure.py``), written
against the mutants that survived the mutation driver (issue 26, item 5).

The references are written here, not taken from the module: the generators
from the soft-finger formulas, and SciPy's HiGHS LP for "the columns
positively span R^6" (rank 6 and a strictly positive combination at zero)
and for the simplex's margin ``max t``. Plus a property: force closure does
not change under a rigid motion of the contacts, nor when they swap.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from mabgrasp.mesh import closure as cl


def _generators(x1, n1, x2, n2, mu, facets, torsion):
    """(6, 2 facets + 4) generators, column order as documented: per contact the
    facets at angles 2 pi l / facets, then the two torsional wrenches (+, -)."""
    r, rho = 0.5 * (x1 + x2), max(0.5 * np.linalg.norm(x2 - x1), 1e-6)
    cols = []
    for x, n, v in ((x1, n1, x2 - x1), (x2, n2, x1 - x2)):
        t1 = v - (v @ n) * n
        if np.linalg.norm(t1) < 1e-9:  # along the normal: any perpendicular
            t1 = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
        t1 = t1 / np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        arm = (x - r) / rho
        for th in 2 * np.pi * np.arange(facets) / facets:
            f = n + mu * (np.cos(th) * t1 + np.sin(th) * t2)
            cols.append(np.r_[f, np.cross(arm, f)])
        for s in (1.0, -1.0):
            cols.append(np.r_[n, np.cross(arm, n) + s * mu * torsion / rho * n])
    return np.array(cols).T


def _lp_margin(w):
    """``max t`` s.t. ``w lam = 0``, ``sum lam = 1``, ``lam >= t`` (HiGHS); None if infeasible."""
    d, n = w.shape
    # Variables lam (n) and t; minimise -t.
    c = np.r_[np.zeros(n), -1.0]
    a_eq = np.vstack([np.c_[w, np.zeros(d)], np.r_[np.ones(n), 0.0]])
    b_eq = np.r_[np.zeros(d), 1.0]
    a_ub = np.c_[-np.eye(n), np.ones(n)]  # t - lam_i <= 0
    res = linprog(
        c,
        A_ub=a_ub,
        b_ub=np.zeros(n),
        A_eq=a_eq,
        b_eq=b_eq,
        bounds=[(0, None)] * n + [(0, None)],
        method="highs",
    )
    return float(-res.fun) if res.status == 0 else None


def _spans_reference(w):
    m = _lp_margin(w)
    return np.linalg.matrix_rank(w, tol=1e-7) == 6 and m is not None and m > 1e-7, m


def _pair(rng, spread):
    x1 = rng.normal(size=3) * 0.02
    x2 = x1 + rng.normal(size=3) * 0.03
    v = (x2 - x1) / np.linalg.norm(x2 - x1)
    n1 = v + spread * rng.normal(size=3)
    n2 = -v + spread * rng.normal(size=3)
    return x1, n1 / np.linalg.norm(n1), x2, n2 / np.linalg.norm(n2)


def test_wrenches_are_the_documented_generators():
    rng = np.random.default_rng(21)
    for facets in (3, 4, 7):
        for _ in range(10):
            x1, n1, x2, n2 = _pair(rng, 0.6)
            mu, tor = rng.uniform(0.1, 1.0), rng.uniform(0.001, 0.02)
            got = cl.contact_wrenches(x1, n1, x2, n2, mu, facets, tor)
            assert got.shape == (6, 2 * facets + 4)
            np.testing.assert_allclose(
                got, _generators(x1, n1, x2, n2, mu, facets, tor), atol=1e-12
            )


def test_coincident_contacts_use_the_rho_floor():
    x = np.array([0.01, -0.02, 0.03])
    n1, n2 = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0])
    w = cl.contact_wrenches(x, n1, x.copy(), n2, 0.5, 4, 0.01)
    # Arms are zero; the torsional wrenches are +-mu torsion / 1e-6 along n.
    assert np.isfinite(w).all()
    np.testing.assert_allclose(w[3:, 4], 0.5 * 0.01 / 1e-6 * n1, rtol=1e-12)
    np.testing.assert_allclose(w[3:, 5], -0.5 * 0.01 / 1e-6 * n1, rtol=1e-12)


@pytest.mark.parametrize(
    "n",
    [
        (1, 0, 0),
        (0, 1, 0),
        (0, 0, 1),
        (0, 0, -1),
        (-1, 0, 0),
        (0.6, 0.8, 0),
        (0, 0.6, -0.8),
        (0.48, 0.6, 0.64),
    ],
)
def test_tangents_along_the_normal_are_any_orthonormal_pair(n):
    n = np.asarray(n, float)
    n /= np.linalg.norm(n)
    for v in (n, -2.5 * n, np.zeros(3)):
        t = np.array(cl._tangents(*n, *v))
        t1, t2 = t[:3], t[3:]
        assert np.isfinite(t).all()
        assert np.linalg.norm(t1) == pytest.approx(1.0, abs=1e-12)
        assert t1 @ n == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(t2, np.cross(n, t1), atol=1e-12)


def test_tangents_follow_the_given_direction():
    rng = np.random.default_rng(22)
    for _ in range(20):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        v = rng.normal(size=3)
        t = np.array(cl._tangents(*n, *v))
        ref = v - (v @ n) * n
        np.testing.assert_allclose(t[:3], ref / np.linalg.norm(ref), atol=1e-12)
        np.testing.assert_allclose(t[3:], np.cross(n, ref / np.linalg.norm(ref)), atol=1e-12)


def test_margin_is_the_lp_optimum():
    """The simplex's ``max t`` equals HiGHS's on random column sets, feasible or not."""
    rng = np.random.default_rng(23)
    feasible = 0
    for trial in range(60):
        n = int(rng.integers(7, 20))
        w = rng.normal(size=(6, n))
        if trial % 3 == 0:  # a positive combination at zero: feasible
            w[:, -1] = -w[:, :-1] @ rng.uniform(0.2, 1.0, n - 1)
        ref = _lp_margin(w)
        tab, basis = np.empty((8, n + 9)), np.empty(7, np.int64)
        got = cl._max_margin(w, n, tab, basis)
        if ref is None:
            assert got == -1.0
        else:
            feasible += 1
            assert got == pytest.approx(ref, abs=1e-9)
    assert feasible >= 20


@pytest.mark.parametrize("seed", range(4))
def test_positive_span_matches_the_lp_reference(seed):
    rng = np.random.default_rng(100 + seed)
    seen = set()
    for _ in range(50):
        n = int(rng.integers(6, 16))
        w = rng.normal(size=(6, n)) * rng.uniform(0.1, 10.0)
        if rng.random() < 0.4:
            w[:, -1] = -w[:, :-1] @ rng.uniform(0.1, 1.0, n - 1)
        if rng.random() < 0.2:
            w[int(rng.integers(6))] = 0.0  # rank 5
        ref, m = _spans_reference(w)
        if m is not None and 0 < m < 1e-6:
            continue
        assert cl.positive_span(w) == ref
        seen.add(ref)
    assert seen == {True, False}


def test_positive_span_small_cases():
    e = np.eye(6)
    assert cl.positive_span(np.hstack([e, -e]))
    assert not cl.positive_span(np.hstack([e, -e[:, :5]]))
    # The simplex of 7 points around the origin spans; shifted off it, not.
    s = np.hstack([e, -np.ones((6, 1))])
    assert cl.positive_span(s)
    assert not cl.positive_span(s + 2.0)
    assert not cl.positive_span(np.zeros((6, 8)))


def test_rank_test_counts_small_pivots_as_zero():
    rng = np.random.default_rng(24)
    w = rng.normal(size=(6, 10))
    assert cl._rank6(w, 10, 1e-9)
    assert not cl._rank6(w, 5, 1e-9), "5 columns have rank 5"
    w5 = w.copy()
    w5[4] = 0.3 * w5[0] - 2.0 * w5[2]
    assert not cl._rank6(w5, 10, 1e-9)
    w5[4] += 1e-3 * rng.normal(size=10)
    assert cl._rank6(w5, 10, 1e-9) and not cl._rank6(w5, 10, 1e-3)
    # Only the first ncol columns count.
    w6 = np.hstack([w[:, :5], np.zeros((6, 1)), w[:, 5:]])
    assert not cl._rank6(w6, 6, 1e-9) and cl._rank6(w6, 11, 1e-9)
    assert not cl._rank6(np.zeros((6, 4)), 4, 1e-9)


def test_force_closure_matches_the_lp_reference_on_random_pairs():
    rng = np.random.default_rng(25)
    outcomes = []
    for _ in range(80):
        x1, n1, x2, n2 = _pair(rng, rng.uniform(0.1, 1.0))
        mu, facets, tor = rng.uniform(0.2, 1.0), int(rng.integers(3, 9)), rng.uniform(0, 0.02)
        ref, m = _spans_reference(_generators(x1, n1, x2, n2, mu, facets, tor))
        if m is not None and 0 < m < 1e-6:
            continue
        assert cl.fc_lp(x1, n1, x2, n2, mu, facets, tor) == ref
        w, tab, basis = cl.scratch(facets)
        assert cl.fc_lp_into(x1, n1, x2, n2, mu, facets, tor, w, tab, basis) == ref
        outcomes.append(ref)
    assert 0.2 < np.mean(outcomes) < 0.8


def test_no_friction_never_closes():
    x1, x2 = np.array([-0.02, 0.0, 0.0]), np.array([0.02, 0.0, 0.0])
    n1, n2 = np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])
    w, tab, basis = cl.scratch(6)
    for mu in (0.0, -0.3):
        assert not cl.fc_lp(x1, n1, x2, n2, mu, 6, 0.01)
        assert not cl.fc_lp_into(x1, n1, x2, n2, mu, 6, 0.01, w, tab, basis)
        assert not cl.fc_nguyen(x1, n1, x2, n2, mu)
    assert cl.fc_lp(x1, n1, x2, n2, 1e-3, 6, 0.01)
    assert cl.fc_nguyen(x1, n1, x2, n2, 1e-3)
    assert not cl.fc_nguyen(x1, n1, x1.copy(), n2, 0.5), "coincident contacts"


def test_nguyen_is_both_normals_within_the_friction_angle():
    """Generic pairs: closed iff the contact line makes an angle below
    atan(mu) with n1 and with -n2 (angles by arccos, away from the boundary)."""
    rng = np.random.default_rng(26)
    seen = set()
    for _ in range(200):
        x1, n1, x2, n2 = _pair(rng, rng.uniform(0.1, 1.0))
        mu = rng.uniform(0.1, 1.5)
        v = (x2 - x1) / np.linalg.norm(x2 - x1)
        a1 = math.acos(np.clip(v @ n1, -1, 1))
        a2 = math.acos(np.clip(-v @ n2, -1, 1))
        half = math.atan(mu)
        if min(abs(a1 - half), abs(a2 - half)) < 1e-6:
            continue
        ref = a1 < half and a2 < half
        assert cl.fc_nguyen(x1, n1, x2, n2, mu) == ref
        seen.add(ref)
    assert seen == {True, False}


def test_nguyen_is_strict_at_the_cone_half_angle():
    """The line at angle ``th`` to both normals closes iff ``tan th < mu``."""
    x1, x2 = np.zeros(3), np.array([0.05, 0.0, 0.0])
    for th in (0.1, 0.4, 0.7, 1.0):
        n1 = np.array([math.cos(th), math.sin(th), 0.0])
        n2 = np.array([-math.cos(th), 0.0, math.sin(th)])
        for mu in (math.tan(th) * (1 - 1e-9), math.tan(th) * (1 + 1e-9)):
            assert cl.fc_nguyen(x1, n1, x2, n2, mu) == (mu > math.tan(th))
        # One side inside, the other not: open.
        mu = math.tan(th) * 1.01
        n1b = np.array([math.cos(1.2 * th), math.sin(1.2 * th), 0.0])
        assert not cl.fc_nguyen(x1, n1b, x2, n2, mu)
        assert not cl.fc_nguyen(
            x1, n1, x2, np.array([-math.cos(1.2 * th), 0, math.sin(1.2 * th)]), mu
        )
        # Swapping the contacts (their normals with them) changes nothing.
        assert cl.fc_nguyen(x2, n2, x1, n1, mu)


unit = st.floats(-1.0, 1.0, allow_nan=False)
vec = st.tuples(unit, unit, unit)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    vec,
    vec,
    vec,
    vec,
    vec,
    st.floats(0.15, 1.2),
    st.integers(3, 8),
    st.floats(0.0, 0.02),
    st.tuples(unit, unit, unit),
    vec,
)
def test_force_closure_is_invariant_under_a_rigid_motion(
    p1, p2, m1, m2, _, mu, facets, tor, rotvec, shift
):
    x1, x2 = 0.05 * np.array(p1), 0.05 * np.array(p2)
    assume(np.linalg.norm(x2 - x1) > 1e-3)
    v = (x2 - x1) / np.linalg.norm(x2 - x1)
    n1, n2 = v + np.array(m1), -v + np.array(m2)
    assume(np.linalg.norm(n1) > 0.1 and np.linalg.norm(n2) > 0.1)
    n1, n2 = n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2)
    _, m = _spans_reference(_generators(x1, n1, x2, n2, mu, facets, tor))
    assume(m is None or not 0 < m < 1e-6)  # away from the boundary
    # The cone's facets are turned about each normal by the contact line, so
    # they move with a rigid motion, except where a normal lies along the line:
    # there the turn falls back to a world axis, and a cone of few facets can
    # then decide otherwise after a rotation (3 facets, mu 1.18 did).
    assume(min(np.linalg.norm(np.cross(n1, v)), np.linalg.norm(np.cross(n2, v))) > 1e-3)
    r = Rotation.from_rotvec(3.0 * np.array(rotvec)).as_matrix()
    t = 0.1 * np.array(shift)
    before = cl.fc_lp(x1, n1, x2, n2, mu, facets, tor)
    assert cl.fc_lp(r @ x1 + t, r @ n1, r @ x2 + t, r @ n2, mu, facets, tor) == before
    assert cl.fc_lp(x2, n2, x1, n1, mu, facets, tor) == before
    nguyen = cl.fc_nguyen(x1, n1, x2, n2, mu)
    assert cl.fc_nguyen(r @ x1 + t, r @ n1, r @ x2 + t, r @ n2, mu) == nguyen
