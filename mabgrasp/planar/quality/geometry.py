"""Contacts of a few unperturbed grasps, in numpy (the result's geometry).

The same jaw march as :mod:`mabgrasp.planar.quality.contacts` (steps of ``MARCH_STEP``
cells from where the axis enters the grid, bisection, a final secant step,
central-difference normals), written with numpy so that reporting the chosen
grasps compiles no numba kernel: the planner's result needs the contacts of one
grasp, or ``--top N`` of them, and the numba version costs ~4 s of compilation
on a cold cache for microseconds of work. The tests check both agree.
"""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.planar.quality.contacts import _BISECT, _GRAD_H, MARCH_STEP


def _bilinear(g: np.ndarray, x, y):
    """Bilinear interpolation of ``g[y, x]`` (arrays or scalars), clamped to the grid."""
    m = g.shape[0]
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, m - 1.0)
    y = np.clip(np.asarray(y, dtype=np.float64), 0.0, m - 1.0)
    i = np.minimum(x.astype(np.int64), m - 2)
    j = np.minimum(y.astype(np.int64), m - 2)
    fx = x - i
    fy = y - j
    return ((g[j, i] * (1.0 - fx) + g[j, i + 1] * fx) * (1.0 - fy)
            + (g[j + 1, i] * (1.0 - fx) + g[j + 1, i + 1] * fx) * fy)


def _box_interval(sx: float, sy: float, dx: float, dy: float, hi: float) -> tuple[float, float]:
    t0, t1 = -1e300, 1e300
    for s, d in ((sx, dx), (sy, dy)):
        if abs(d) < 1e-15:
            if s < 0.0 or s > hi:
                return 1.0, 0.0
        else:
            a, b = (0.0 - s) / d, (hi - s) / d
            if a > b:
                a, b = b, a
            t0, t1 = max(t0, a), min(t1, b)
    return max(t0, 0.0), t1


def _march(g: np.ndarray, sx: float, sy: float, dx: float, dy: float, step: float) -> float:
    """Distance from ``s`` along ``d`` to the first SDF crossing, or -1."""
    t0, t1 = _box_interval(sx, sy, dx, dy, g.shape[0] - 1.0)
    if t1 <= t0:
        return -1.0
    # The kernel's sequence t0, t0 + step, ... with the last step cut at t1.
    n = max(1, math.ceil((t1 - t0) / step))
    ts = np.minimum(t0 + step * np.arange(n + 1), t1)
    vs = _bilinear(g, sx + ts * dx, sy + ts * dy)
    inside = np.flatnonzero(vs <= 0.0)
    if inside.size == 0:
        return -1.0
    i = int(inside[0])
    if i == 0:
        return float(ts[0])
    a, va, b, vb = float(ts[i - 1]), float(vs[i - 1]), float(ts[i]), float(vs[i])
    for _ in range(_BISECT):
        mid = 0.5 * (a + b)
        vm = float(_bilinear(g, sx + mid * dx, sy + mid * dy))
        if vm <= 0.0:
            b, vb = mid, vm
        else:
            a, va = mid, vm
    return a + (b - a) * va / (va - vb)


def _normal(g: np.ndarray, x: float, y: float) -> tuple[float, float, bool]:
    h = _GRAD_H
    gx = float(_bilinear(g, x + h, y) - _bilinear(g, x - h, y))
    gy = float(_bilinear(g, x, y + h) - _bilinear(g, x, y - h))
    nrm = math.hypot(gx, gy)
    if nrm < 1e-12:
        return 0.0, 0.0, False
    return gx / nrm, gy / nrm, True


def grasp_contacts(grid: np.ndarray, center, angle: float, radius: float,
                   step: float = MARCH_STEP):
    """Both contacts and outward normals of one grasp axis on ``grid``.

    Parameters
    ----------
    grid : (M, M) float
        SDF, ``grid[y, x]``, in cells.
    center : (2,) float
        Axis centre ``(x, y)`` in grid coordinates.
    angle : float
        Axis angle (rad); jaw 1 starts at ``center - radius * d`` and closes along ``+d``.
    radius : float
        Jaw start distance from the centre, in cells.
    step : float
        March step in cells.

    Returns
    -------
    ok : bool
        Both jaws meet the shape and both normals are defined.
    c1, n1, c2, n2 : (2,) float64
        Contacts (grid coordinates) and unit outward normals; zeros when not ``ok``.
    """
    g = np.asarray(grid, dtype=np.float64)
    dx, dy = math.cos(angle), math.sin(angle)
    cx, cy = float(center[0]), float(center[1])
    s1 = (cx - radius * dx, cy - radius * dy)
    s2 = (cx + radius * dx, cy + radius * dy)
    zero = np.zeros(2)
    t1 = _march(g, s1[0], s1[1], dx, dy, step)
    t2 = _march(g, s2[0], s2[1], -dx, -dy, step) if t1 >= 0.0 else -1.0
    if t2 < 0.0:
        return False, zero, zero, zero, zero
    c1 = np.array([s1[0] + t1 * dx, s1[1] + t1 * dy])
    c2 = np.array([s2[0] - t2 * dx, s2[1] - t2 * dy])
    n1x, n1y, ok1 = _normal(g, c1[0], c1[1])
    n2x, n2y, ok2 = _normal(g, c2[0], c2[1])
    return ok1 and ok2, c1, np.array([n1x, n1y]), c2, np.array([n2x, n2y])
