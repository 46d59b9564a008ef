"""Jaw contacts on a sampled SDF grid.

Each jaw marches along the (perturbed) grasp axis from its start point until the
bilinearly interpolated SDF changes sign, then the crossing is refined below one
cell by bisection and a final secant step. Outward normals are the normalised
central-difference gradient of the interpolated SDF at the contact.
Coordinates are ``(x, y)`` with ``grid[y, x]``.

The helpers are plain ``njit`` functions, not ``inline="always"``: numba's IR
inlining would copy ``march`` and ``bilinear`` into every caller and about
double the first compile of :func:`evaluate_one`, while LLVM inlines them
anyway, so the kernel runs as fast (figures in ``docs/benchmarks.md``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: March step along the axis, in cells; features thinner than this can be missed.
MARCH_STEP = 0.5
_BISECT = 4
_GRAD_H = 0.5


@numba.njit(cache=True)
def bilinear(g, x, y):
    """Bilinear interpolation of ``g[y, x]``, coordinates clamped to the grid."""
    m = g.shape[0]
    x = min(max(x, 0.0), m - 1.0)
    y = min(max(y, 0.0), m - 1.0)
    i = min(int(x), m - 2)
    j = min(int(y), m - 2)
    fx = x - i
    fy = y - j
    v00 = g[j, i]
    v01 = g[j, i + 1]
    v10 = g[j + 1, i]
    v11 = g[j + 1, i + 1]
    return (v00 * (1.0 - fx) + v01 * fx) * (1.0 - fy) + (v10 * (1.0 - fx) + v11 * fx) * fy


@numba.njit(cache=True)
def _box_interval(sx, sy, dx, dy, hi):
    """Parameter range ``[t0, t1]`` in which ``s + t d`` lies in ``[0, hi]^2``."""
    t0 = -1e300
    t1 = 1e300
    for s, d in ((sx, dx), (sy, dy)):
        if abs(d) < 1e-15:
            if s < 0.0 or s > hi:
                return 1.0, 0.0
        else:
            a = (0.0 - s) / d
            b = (hi - s) / d
            if a > b:
                a, b = b, a
            t0 = max(t0, a)
            t1 = min(t1, b)
    return max(t0, 0.0), t1


@numba.njit(cache=True)
def march(g, sx, sy, dx, dy, step):
    """Distance along unit direction ``d`` from ``s`` to the first SDF crossing.

    Returns -1 when the ray never enters the object. Outside the grid the SDF is
    taken to be positive (shapes are padded, so the border is background).
    """
    hi = g.shape[0] - 1.0
    t0, t1 = _box_interval(sx, sy, dx, dy, hi)
    if t1 <= t0:
        return -1.0
    t = t0
    v = bilinear(g, sx + t * dx, sy + t * dy)
    if v <= 0.0:
        return t
    while t < t1:
        tn = min(t + step, t1)
        vn = bilinear(g, sx + tn * dx, sy + tn * dy)
        if vn <= 0.0:
            a, va, b, vb = t, v, tn, vn
            for _ in range(_BISECT):
                mid = 0.5 * (a + b)
                vm = bilinear(g, sx + mid * dx, sy + mid * dy)
                if vm <= 0.0:
                    b, vb = mid, vm
                else:
                    a, va = mid, vm
            return a + (b - a) * va / (va - vb)
        t, v = tn, vn
    return -1.0


@numba.njit(cache=True)
def outward_normal(g, x, y):
    """Unit outward normal (gradient direction) of the SDF at ``(x, y)``."""
    h = _GRAD_H
    gx = bilinear(g, x + h, y) - bilinear(g, x - h, y)
    gy = bilinear(g, x, y + h) - bilinear(g, x, y - h)
    nrm = math.sqrt(gx * gx + gy * gy)
    if nrm < 1e-12:
        return 0.0, 0.0, False
    return gx / nrm, gy / nrm, True


@numba.njit(cache=True)
def grasp_contacts(g, cx, cy, ang, radius, step):
    """Both contacts of the grasp axis through ``(cx, cy)`` at angle ``ang``.

    Returns ``(ok, c1x, c1y, n1x, n1y, c2x, c2y, n2x, n2y)``; jaw 1 starts at
    ``centre - radius * d`` and moves along ``+d``, jaw 2 the reverse.
    """
    dx = math.cos(ang)
    dy = math.sin(ang)
    s1x, s1y = cx - radius * dx, cy - radius * dy
    s2x, s2y = cx + radius * dx, cy + radius * dy
    t1 = march(g, s1x, s1y, dx, dy, step)
    if t1 < 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    t2 = march(g, s2x, s2y, -dx, -dy, step)
    if t2 < 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    c1x, c1y = s1x + t1 * dx, s1y + t1 * dy
    c2x, c2y = s2x - t2 * dx, s2y - t2 * dy
    n1x, n1y, ok1 = outward_normal(g, c1x, c1y)
    n2x, n2y, ok2 = outward_normal(g, c2x, c2y)
    return ok1 and ok2, c1x, c1y, n1x, n1y, c2x, c2y, n2x, n2y


@numba.njit(cache=True)
def contacts_batch(grids, slots, centers, angles, radius, step):
    """Contacts and normals of unperturbed grasps on given grids.

    Parameters
    ----------
    grids : (S, M, M) float
    slots : (n,) int64
        Grid used by each entry.
    centers : (n, 2) float
    angles : (n,) float
    radius : float
    step : float

    Returns
    -------
    ok : (n,) bool
    c1, n1, c2, n2 : (n, 2) float64
    """
    n = slots.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    c1 = np.zeros((n, 2))
    n1 = np.zeros((n, 2))
    c2 = np.zeros((n, 2))
    n2 = np.zeros((n, 2))
    for e in range(n):
        r = grasp_contacts(grids[slots[e]], centers[e, 0], centers[e, 1], angles[e], radius, step)
        ok[e] = r[0]
        c1[e, 0], c1[e, 1], n1[e, 0], n1[e, 1] = r[1], r[2], r[3], r[4]
        c2[e, 0], c2[e, 1], n2[e, 0], n2[e, 1] = r[5], r[6], r[7], r[8]
    return ok, c1, n1, c2, n2
