"""Force closure of two soft-finger contacts with Coulomb friction (3D).

Each contact ``i`` at ``x_i`` with inward unit normal ``n_i`` and friction
``mu`` contributes the generators of its linearised soft-finger wrench cone
(Murray, Li & Sastry, *A Mathematical Introduction to Robotic Manipulation*,
1994, Sec. 5.2-5.3):

- ``m`` facet forces ``f = n_i + mu (cos th_l t1 + sin th_l t2)`` with wrench
  ``(f, (x_i - r) x f / rho)``;
- two torsional wrenches ``(n_i, ((x_i - r) x n_i +- mu * torsion * n_i) / rho)``
  (a moment about the normal, bounded by the normal force).

The grasp is force closure iff these ``2m + 4`` wrenches positively span R^6:
they span R^6 and some strictly positive combination of them is zero (the
origin is then strictly inside their convex hull). :func:`fc_lp` decides it
exactly with a small simplex (Bland's rule) and a rank test; :func:`fc_nguyen`
is Nguyen's reading (Nguyen, IJRR 1988): the contact line strictly inside
both circular cones. The cones' first tangent ``t1`` follows the contact line,
so the facets are placed the same way for any pose of the object (the test
is equivariant).

``r`` is the contacts' midpoint and ``rho`` half their distance, so torques are
of the order of forces (the test is invariant to both; they condition the LP).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["contact_wrenches", "fc_lp", "fc_nguyen", "positive_span"]

_EPS = 1e-9


@numba.njit(cache=True, inline="always")
def _tangents(n, v):
    """Unit tangents ``t1, t2`` at normal ``n``: ``t1`` along ``v``'s part
    perpendicular to ``n`` (any perpendicular if ``v`` is parallel)."""
    d = v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    t = np.empty(3)
    for a in range(3):
        t[a] = v[a] - d * n[a]
    s = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    if s < 1e-9:
        e = np.zeros(3)
        e[np.argmin(np.abs(n))] = 1.0
        t[0] = n[1] * e[2] - n[2] * e[1]
        t[1] = n[2] * e[0] - n[0] * e[2]
        t[2] = n[0] * e[1] - n[1] * e[0]
        s = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    t /= s
    t2 = np.empty(3)
    t2[0] = n[1] * t[2] - n[2] * t[1]
    t2[1] = n[2] * t[0] - n[0] * t[2]
    t2[2] = n[0] * t[1] - n[1] * t[0]
    return t, t2


@numba.njit(cache=True)
def contact_wrenches(x1, n1, x2, n2, mu, facets, torsion):
    """The ``(6, 2 * facets + 4)`` wrench generators of two soft contacts.

    Parameters
    ----------
    x1, x2 : (3,) float64
        Contact points (m).
    n1, n2 : (3,) float64
        Inward unit normals.
    mu : float
        Friction coefficient.
    facets : int
        Facets per linearised cone.
    torsion : float
        Torsional friction radius (m).

    Returns
    -------
    (6, 2 * facets + 4) float64
    """
    r = 0.5 * (x1 + x2)
    dx = x2 - x1
    half = 0.5 * math.sqrt(dx[0] ** 2 + dx[1] ** 2 + dx[2] ** 2)
    rho = max(half, 1e-6)
    w = np.empty((6, 2 * facets + 4))
    col = 0
    for c in range(2):
        x = x1 if c == 0 else x2
        n = n1 if c == 0 else n2
        v = dx if c == 0 else -dx
        t1, t2 = _tangents(n, v)
        arm = (x - r) / rho
        for ll in range(facets + 2):
            f = n.copy()
            extra = 0.0
            if ll < facets:
                th = 2.0 * math.pi * ll / facets
                f += mu * (math.cos(th) * t1 + math.sin(th) * t2)
            else:
                extra = (1.0 if ll == facets else -1.0) * mu * torsion / rho
            w[0, col] = f[0]
            w[1, col] = f[1]
            w[2, col] = f[2]
            w[3, col] = arm[1] * f[2] - arm[2] * f[1] + extra * n[0]
            w[4, col] = arm[2] * f[0] - arm[0] * f[2] + extra * n[1]
            w[5, col] = arm[0] * f[1] - arm[1] * f[0] + extra * n[2]
            col += 1
    return w


@numba.njit(cache=True)
def _rank6(w, tol):
    """Whether ``w`` ((6, n)) has rank 6: Gaussian elimination with full pivoting
    on a copy; pivots below ``tol`` times the largest entry count as zero."""
    a = w.copy()
    rows, cols = a.shape
    scale = np.abs(a).max()
    if scale == 0.0:
        return False
    used = np.zeros(cols, np.bool_)
    for r in range(rows):
        best, bc = 0.0, -1
        for c in range(cols):
            if not used[c]:
                m = abs(a[r, c])
                if m > best:
                    best, bc = m, c
        # Partial pivoting over the remaining rows too.
        br = r
        for rr in range(r, rows):
            for c in range(cols):
                if not used[c] and abs(a[rr, c]) > best:
                    best, bc, br = abs(a[rr, c]), c, rr
        if best <= tol * scale:
            return False
        if br != r:
            for c in range(cols):
                a[r, c], a[br, c] = a[br, c], a[r, c]
        used[bc] = True
        p = a[r, bc]
        for rr in range(r + 1, rows):
            fac = a[rr, bc] / p
            if fac != 0.0:
                for c in range(cols):
                    a[rr, c] -= fac * a[r, c]
    return True


@numba.njit(cache=True)
def _max_margin(w):
    """``max t`` over ``lam >= t``, ``sum lam = 1``, ``w lam = 0`` (or -1 if
    infeasible), by a two-phase tableau simplex with Bland's rule.

    Variables: ``s = lam - t >= 0`` (n of them), ``t >= 0``, and one artificial
    per row. Rows: ``w s + t (w 1) = 0`` (6) and ``1 s + n t = 1``.
    """
    d, n = w.shape
    m = d + 1
    nv = n + 1 + m  # s, t, artificials
    tab = np.zeros((m + 1, nv + 1))
    for i in range(d):
        tot = 0.0
        for j in range(n):
            tab[i, j] = w[i, j]
            tot += w[i, j]
        tab[i, n] = tot
    for j in range(n):
        tab[d, j] = 1.0
    tab[d, n] = float(n)
    tab[d, nv] = 1.0
    for i in range(m):
        tab[i, n + 1 + i] = 1.0
    basis = np.empty(m, np.int64)
    for i in range(m):
        basis[i] = n + 1 + i
    for phase in range(2):
        # Objective row (to minimise): phase 0 the artificials' sum, phase 1 -t.
        obj = tab[m]
        obj[:] = 0.0
        if phase == 0:
            for i in range(m):
                for j in range(nv + 1):
                    obj[j] -= tab[i, j]
            for i in range(m):
                obj[n + 1 + i] = 0.0
        else:
            obj[n] = -1.0
            for i in range(m):
                b = basis[i]
                if obj[b] != 0.0:
                    f = obj[b]
                    for j in range(nv + 1):
                        obj[j] -= f * tab[i, j]
        limit = n + 1 if phase == 1 else nv
        for _ in range(200):
            enter = -1
            for j in range(limit):
                if obj[j] < -_EPS:
                    enter = j
                    break
            if enter < 0:
                break
            leave, best = -1, 0.0
            for i in range(m):
                if tab[i, enter] > _EPS:
                    ratio = tab[i, nv] / tab[i, enter]
                    if leave < 0 or ratio < best - 1e-12 or (
                        abs(ratio - best) <= 1e-12 and basis[i] < basis[leave]
                    ):
                        leave, best = i, ratio
            if leave < 0:
                break  # unbounded: cannot happen on this bounded polytope
            p = tab[leave, enter]
            for j in range(nv + 1):
                tab[leave, j] /= p
            for i in range(m + 1):
                if i != leave and tab[i, enter] != 0.0:
                    f = tab[i, enter]
                    for j in range(nv + 1):
                        tab[i, j] -= f * tab[leave, j]
            basis[leave] = enter
        if phase == 0 and -tab[m, nv] > 1e-9:
            return -1.0
    for i in range(m):
        if basis[i] == n:
            return tab[i, nv]
    return 0.0


@numba.njit(cache=True)
def positive_span(w):
    """Whether the columns of ``w`` ((6, n)) positively span R^6 (origin strictly
    inside their convex hull)."""
    if not _rank6(w, 1e-9):
        return False
    return _max_margin(w) > 1e-9


@numba.njit(cache=True)
def fc_lp(x1, n1, x2, n2, mu, facets, torsion):
    """Exact force closure of two soft contacts (see the module docstring).

    Returns
    -------
    bool
    """
    if mu <= 0.0:
        return False  # frictionless: two contacts never close in 3D
    return positive_span(contact_wrenches(x1, n1, x2, n2, mu, facets, torsion))


@numba.njit(cache=True)
def fc_nguyen(x1, n1, x2, n2, mu):
    """Nguyen's antipodal test: the contact line strictly inside both cones.

    Parameters
    ----------
    x1, x2 : (3,) float64
    n1, n2 : (3,) float64
        Inward unit normals.
    mu : float

    Returns
    -------
    bool
    """
    dx = x2 - x1
    dn = math.sqrt(dx[0] ** 2 + dx[1] ** 2 + dx[2] ** 2)
    if dn <= 0.0 or mu <= 0.0:
        return False
    c = math.cos(math.atan(mu))
    c1 = (dx[0] * n1[0] + dx[1] * n1[1] + dx[2] * n1[2]) / dn
    c2 = -(dx[0] * n2[0] + dx[1] * n2[1] + dx[2] * n2[2]) / dn
    return c1 > c and c2 > c
