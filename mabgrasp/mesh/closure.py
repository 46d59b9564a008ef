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

__all__ = [
    "contact_wrenches",
    "fc_lp",
    "fc_lp_into",
    "fc_nguyen",
    "fill_wrenches",
    "positive_span",
    "scratch",
]

_EPS = 1e-9


@numba.njit(cache=True)
def _tangents(nx, ny, nz, vx, vy, vz):
    """Unit tangents ``t1, t2`` at normal ``n``: ``t1`` along ``v``'s part
    perpendicular to ``n`` (any perpendicular if ``v`` is parallel)."""
    d = vx * nx + vy * ny + vz * nz
    tx, ty, tz = vx - d * nx, vy - d * ny, vz - d * nz
    s = math.sqrt(tx * tx + ty * ty + tz * tz)
    if s < 1e-9:
        ax, ay, az = abs(nx), abs(ny), abs(nz)
        if ax <= ay and ax <= az:
            tx, ty, tz = 0.0, -nz, ny
        elif ay <= az:
            tx, ty, tz = nz, 0.0, -nx
        else:
            tx, ty, tz = -ny, nx, 0.0
        s = math.sqrt(tx * tx + ty * ty + tz * tz)
    tx, ty, tz = tx / s, ty / s, tz / s
    return tx, ty, tz, ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx


@numba.njit(cache=True)
def fill_wrenches(x1, n1, x2, n2, mu, facets, torsion, w):
    """Write the ``(6, 2 * facets + 4)`` wrench generators of two soft contacts
    into ``w`` (no allocation: the kernel calls this once a pull).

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
    w : (6, >= 2 * facets + 4) float64
    """
    rx, ry, rz = 0.5 * (x1[0] + x2[0]), 0.5 * (x1[1] + x2[1]), 0.5 * (x1[2] + x2[2])
    dx, dy, dz = x2[0] - x1[0], x2[1] - x1[1], x2[2] - x1[2]
    rho = max(0.5 * math.sqrt(dx * dx + dy * dy + dz * dz), 1e-6)
    col = 0
    for c in range(2):
        x = x1 if c == 0 else x2
        n = n1 if c == 0 else n2
        sg = 1.0 if c == 0 else -1.0
        nx, ny, nz = n[0], n[1], n[2]
        t1x, t1y, t1z, t2x, t2y, t2z = _tangents(nx, ny, nz, sg * dx, sg * dy, sg * dz)
        ax, ay, az = (x[0] - rx) / rho, (x[1] - ry) / rho, (x[2] - rz) / rho
        for ll in range(facets + 2):
            fx, fy, fz = nx, ny, nz
            extra = 0.0
            if ll < facets:
                th = 2.0 * math.pi * ll / facets
                cs, sn = mu * math.cos(th), mu * math.sin(th)
                fx += cs * t1x + sn * t2x
                fy += cs * t1y + sn * t2y
                fz += cs * t1z + sn * t2z
            else:
                extra = (1.0 if ll == facets else -1.0) * mu * torsion / rho
            w[0, col] = fx
            w[1, col] = fy
            w[2, col] = fz
            w[3, col] = ay * fz - az * fy + extra * nx
            w[4, col] = az * fx - ax * fz + extra * ny
            w[5, col] = ax * fy - ay * fx + extra * nz
            col += 1


@numba.njit(cache=True)
def contact_wrenches(x1, n1, x2, n2, mu, facets, torsion):
    """The ``(6, 2 * facets + 4)`` wrench generators of two soft contacts
    (see :func:`fill_wrenches`)."""
    w = np.empty((6, 2 * facets + 4))
    fill_wrenches(x1, n1, x2, n2, mu, facets, torsion, w)
    return w


@numba.njit(cache=True)
def _rank6(w, ncol, tol):
    """Whether the first ``ncol`` columns of ``w`` ((6, n)) have rank 6: the
    6 x 6 Gram matrix ``w w^T`` is factored (symmetric elimination with
    diagonal pivoting); a pivot below ``tol`` times the largest diagonal
    counts as zero."""
    gram = np.empty((6, 6))
    for i in range(6):
        for j in range(i, 6):
            acc = 0.0
            for c in range(ncol):
                acc += w[i, c] * w[j, c]
            gram[i, j] = acc
            gram[j, i] = acc
    scale = 0.0
    for i in range(6):
        scale = max(scale, gram[i, i])
    if scale <= 0.0:
        return False
    done = np.zeros(6, np.bool_)
    for _ in range(6):
        p, best = -1, 0.0
        for i in range(6):
            if not done[i] and gram[i, i] > best:
                p, best = i, gram[i, i]
        if p < 0 or best <= tol * scale:
            return False
        done[p] = True
        for i in range(6):
            if not done[i]:
                f = gram[i, p] / best
                for j in range(6):
                    gram[i, j] -= f * gram[p, j]
    return True


@numba.njit(cache=True)
def _max_margin(w, n, tab, basis):
    """``max t`` over ``lam >= t``, ``sum lam = 1``, ``w lam = 0`` (or -1 if
    infeasible), by a two-phase tableau simplex with Bland's rule.

    Variables: ``s = lam - t >= 0`` (n of them), ``t >= 0``, and one artificial
    per row. Rows: ``w s + t (w 1) = 0`` (6) and ``1 s + n t = 1``.
    """
    d = w.shape[0]
    m = d + 1
    nv = n + 1 + m  # s, t, artificials
    tab[: m + 1, : nv + 1] = 0.0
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
                    if (
                        leave < 0
                        or ratio < best - 1e-12
                        or (abs(ratio - best) <= 1e-12 and basis[i] < basis[leave])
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
def _spans(w, n, tab, basis):
    if not _rank6(w, n, 1e-9):
        return False
    return _max_margin(w, n, tab, basis) > 1e-9


@numba.njit(cache=True)
def positive_span(w):
    """Whether the columns of ``w`` ((6, n)) positively span R^6 (origin strictly
    inside their convex hull)."""
    n = w.shape[1]
    return _spans(w, n, np.empty((8, n + 9)), np.empty(7, np.int64))


@numba.njit(cache=True)
def scratch(facets):
    """Buffers for :func:`fc_lp_into` at ``facets`` facets: wrenches, tableau, basis."""
    n = 2 * facets + 4
    return np.empty((6, n)), np.empty((8, n + 9)), np.empty(7, np.int64)


@numba.njit(cache=True)
def fc_lp_into(x1, n1, x2, n2, mu, facets, torsion, w, tab, basis):
    """:func:`fc_lp` with caller-owned buffers (from :func:`scratch`)."""
    if mu <= 0.0:
        return False
    fill_wrenches(x1, n1, x2, n2, mu, facets, torsion, w)
    return _spans(w, 2 * facets + 4, tab, basis)


@numba.njit(cache=True)
def fc_lp(x1, n1, x2, n2, mu, facets, torsion):
    """Exact force closure of two soft contacts (see the module docstring).

    Returns
    -------
    bool
    """
    if mu <= 0.0:
        return False  # frictionless: two contacts never close in 3D
    w, tab, basis = scratch(facets)
    return fc_lp_into(x1, n1, x2, n2, mu, facets, torsion, w, tab, basis)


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
    dx, dy, dz = x2[0] - x1[0], x2[1] - x1[1], x2[2] - x1[2]
    dn = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dn <= 0.0 or mu <= 0.0:
        return False
    c = 1.0 / math.sqrt(1.0 + mu * mu)  # cos(atan(mu))
    c1 = (dx * n1[0] + dy * n1[1] + dz * n1[2]) / dn
    c2 = -(dx * n2[0] + dy * n2[1] + dz * n2[2]) / dn
    return c1 > c and c2 > c
