"""Closing a parallel-jaw gripper on a sampled signed distance (3D).

The sampled SDF is the mean grid plus, with shape uncertainty, one smooth
perturbation grid (:mod:`mabgrasp.mesh.field`), both trilinear. A grasp is a
centre ``c``, a unit closing axis ``a`` and a unit approach ``b``; the jaws
open to ``half = max_width / 2`` on either side of ``c`` and close along
``-+a`` (as the 2D jaws of Laskey et al., Sec. III, march along the grasp axis).

It fails if, at the open width, a finger or the palm is in the object, or if
anything lies behind the palm within the hand's cross-section (the path the
hand came along). These are three boxes in the gripper's frame, as the
physics check's gripper is built (:mod:`mabgrasp.physics.mesh_scene`): each
finger with its pad (``pad_depth`` thick outside the pad face, ``pad_width``
across, from the tip back to the palm face), and the palm's cross-section
(the open hand's full width with both fingers) from the palm face back to
the grid's edge. A box is checked by bisection on a distance bound, and a
jaw's contact by sphere tracing; both need the field to be a distance (the
mean grid is one to ~0.15 cells; a perturbation of a few mm with a
correlation length of 10 mm changes slopes by well under one).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

__all__ = ["Surface", "close_jaws", "field_at", "field_grad"]


class Surface(NamedTuple):
    """One sampled signed distance: the mean grid plus a perturbation grid.

    Attributes
    ----------
    sdf : (nx, ny, nz) float32
        Mean signed distance (m), node ``(i, j, k)`` at ``origin + cell * (i, j, k)``.
    origin : (3,) float64
    cell : float
    inv_cell : float
    hi : (3,) float64
        Far corner of the mean grid (m): lines stop there.
    has_field : bool
        Whether ``delta`` is added (shape uncertainty on).
    delta : (cx, cy, cz) float32
        Perturbation (m) on its own coarser grid.
    f_origin : (3,) float64
    f_inv_cell : float
    """

    sdf: np.ndarray
    origin: np.ndarray
    cell: float
    inv_cell: float
    hi: np.ndarray
    has_field: bool
    delta: np.ndarray
    f_origin: np.ndarray
    f_inv_cell: float


#: Smallest sphere-tracing step (cells) and the contact tolerance (cells).
MIN_STEP = 0.5
TOL = 0.02


@numba.njit(cache=True)
def _tri(values, ox, oy, oz, inv, x, y, z):
    nx, ny, nz = values.shape
    gx = min(max((x - ox) * inv, 0.0), nx - 1.000001)
    gy = min(max((y - oy) * inv, 0.0), ny - 1.000001)
    gz = min(max((z - oz) * inv, 0.0), nz - 1.000001)
    i, j, k = int(gx), int(gy), int(gz)
    fx, fy, fz = gx - i, gy - j, gz - k
    c00 = values[i, j, k] + fx * (values[i + 1, j, k] - values[i, j, k])
    c10 = values[i, j + 1, k] + fx * (values[i + 1, j + 1, k] - values[i, j + 1, k])
    c01 = values[i, j, k + 1] + fx * (values[i + 1, j, k + 1] - values[i, j, k + 1])
    c11 = values[i, j + 1, k + 1] + fx * (values[i + 1, j + 1, k + 1] - values[i, j + 1, k + 1])
    c0 = c00 + fy * (c10 - c00)
    c1 = c01 + fy * (c11 - c01)
    return c0 + fz * (c1 - c0)


@numba.njit(cache=True)
def field_at(g, x, y, z):
    """The sampled signed distance (m) at ``(x, y, z)``; ``g`` is a
    :class:`~mabgrasp.mesh.kernel.Surface`."""
    d = _tri(g.sdf, g.origin[0], g.origin[1], g.origin[2], g.inv_cell, x, y, z)
    if g.has_field:
        d += _tri(g.delta, g.f_origin[0], g.f_origin[1], g.f_origin[2], g.f_inv_cell, x, y, z)
    return d


@numba.njit(cache=True)
def field_grad(g, x, y, z):
    """Unit outward normal: the central-difference gradient of :func:`field_at`
    with a half-cell step (smoother than the trilinear cell's own slope)."""
    h = 0.5 * g.cell
    gx = field_at(g, x + h, y, z) - field_at(g, x - h, y, z)
    gy = field_at(g, x, y + h, z) - field_at(g, x, y - h, z)
    gz = field_at(g, x, y, z + h) - field_at(g, x, y, z - h)
    s = math.sqrt(gx * gx + gy * gy + gz * gz)
    if s == 0.0:
        return 0.0, 0.0, 0.0
    return gx / s, gy / s, gz / s


@numba.njit(cache=True)
def _march(g, px, py, pz, dx, dy, dz, length):
    """Distance along ``d`` from ``p`` to the first surface crossing within
    ``length`` (sub-voxel: the last step is cut where the field, linear along
    it, crosses zero), or -1."""
    s = 0.0
    floor = MIN_STEP * g.cell
    prev = field_at(g, px, py, pz)
    if prev <= 0.0:
        return -1.0
    while s < length:
        step = max(prev, floor)
        s2 = min(s + step, length)
        d = field_at(g, px + s2 * dx, py + s2 * dy, pz + s2 * dz)
        if d <= TOL * g.cell:
            if d <= 0.0:
                return s + (s2 - s) * prev / (prev - d)
            return s2
        s, prev = s2, d
    return -1.0


#: Depth of the box stack of :func:`_free_box` (a binary split per level:
#: ample for a box 2^20 leaves long on each axis).
STACK = 64


@numba.njit(cache=True)
def _free_box(g, c, a, e, b, lo_a, hi_a, lo_e, hi_e, lo_b, hi_b, stack):
    """Whether the box ``c + u_a a + u_e e + u_b b`` (``u`` in
    ``[lo_a, hi_a] x [lo_e, hi_e] x [lo_b, hi_b]``, m; ``a, e, b`` orthonormal)
    is out of the object; ``stack`` is (:data:`STACK`, 6) scratch.

    Bisection on a distance bound: a box whose centre reads more than its
    half-diagonal is free (the field is a distance, so nothing of the object
    is nearer); a centre at or below zero is in the object; otherwise the box
    is cut in two across its longest side, down to boxes of one cell, whose
    centre alone decides. So a free box costs a few reads, and only the parts
    near the surface are refined. A box outside the grid is free (nothing of
    the object lies beyond it).
    """
    stack[0, 0], stack[0, 1], stack[0, 2] = lo_a, lo_e, lo_b
    stack[0, 3], stack[0, 4], stack[0, 5] = hi_a, hi_e, hi_b
    top = 1
    leaf = 0.5 * g.cell
    while top > 0:
        top -= 1
        la, le, lb = stack[top, 0], stack[top, 1], stack[top, 2]
        ha, he, hb = stack[top, 3], stack[top, 4], stack[top, 5]
        ma, me, mb = 0.5 * (la + ha), 0.5 * (le + he), 0.5 * (lb + hb)
        ra, re, rb = 0.5 * (ha - la), 0.5 * (he - le), 0.5 * (hb - lb)
        x = c[0] + ma * a[0] + me * e[0] + mb * b[0]
        y = c[1] + ma * a[1] + me * e[1] + mb * b[1]
        z = c[2] + ma * a[2] + me * e[2] + mb * b[2]
        # The box's extent along each world axis: outside the grid, free.
        wx = ra * abs(a[0]) + re * abs(e[0]) + rb * abs(b[0])
        wy = ra * abs(a[1]) + re * abs(e[1]) + rb * abs(b[1])
        wz = ra * abs(a[2]) + re * abs(e[2]) + rb * abs(b[2])
        if (
            x + wx < g.origin[0]
            or y + wy < g.origin[1]
            or z + wz < g.origin[2]
            or x - wx > g.hi[0]
            or y - wy > g.hi[1]
            or z - wz > g.hi[2]
        ):
            continue
        d = field_at(g, x, y, z)
        if d <= 0.0:
            return False
        if d * d > ra * ra + re * re + rb * rb:
            continue
        if ra <= leaf and re <= leaf and rb <= leaf:
            continue
        if top + 2 > STACK:
            return False  # not reached for boxes under 2^20 cells a side
        for q in range(6):
            stack[top + 1, q] = stack[top, q]
        if ra >= re and ra >= rb:
            stack[top, 3] = ma
            stack[top + 1, 0] = ma
        elif re >= rb:
            stack[top, 4] = me
            stack[top + 1, 1] = me
        else:
            stack[top, 5] = mb
            stack[top + 1, 2] = mb
        top += 2
    return True


@numba.njit(cache=True)
def close_jaws(g, grip, c0, c1, c2, a0, a1, a2, b0, b1, b2, out):
    """Close the jaws at centre ``c`` along axis ``a`` with approach ``b``
    (given as scalars: the kernel keeps them in registers).

    Parameters
    ----------
    g : Surface
        The sampled SDF (mean grid and perturbation).
    grip : (7,) float64
        ``half_open, min_width, pad_width, pad_height, finger_length, reach,
        pad_depth`` (m); ``reach`` is how far behind the palm face the hand's
        path is checked (the grid's diagonal).
    c0, c1, c2, a0, a1, a2, b0, b1, b2 : float
        Centre ``c`` (m), unit closing axis ``a``, unit approach ``b``
        (perpendicular to ``a``).
    out : (12,) float64
        May alias the inputs' storage; receives the contacts ``x1, x2`` and
        inward unit normals ``n1, n2`` (``x1`` on the ``-a`` side).

    Returns
    -------
    int
        0 closed on the object; 1 collision at the open width or on the
        approach; 2 a jaw met nothing; 3 contacts closer than ``min_width``.
    """
    half, min_w, pad_w, pad_h, fl, reach = grip[0], grip[1], grip[2], grip[3], grip[4], grip[5]
    depth = grip[6]
    c = (c0, c1, c2)
    a = (a0, a1, a2)
    b = (b0, b1, b2)
    e = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
    tip = 0.5 * pad_h
    across = 0.5 * pad_w
    # Each finger with its pad: pad_depth thick outside the pad face at
    # +-half, pad_width across, from the tip back to the palm face.
    # One scratch stack for the three boxes: allocated once a closing.
    stack = np.empty((STACK, 6))
    if not _free_box(g, c, a, e, b, half, half + depth, -across, across, -fl, tip, stack):
        return 1
    if not _free_box(g, c, a, e, b, -half - depth, -half, -across, across, -fl, tip, stack):
        return 1
    # The palm, as wide as the open hand with its fingers, and the path the
    # hand came along: its cross-section from the palm face back ``reach``.
    if not _free_box(
        g, c, a, e, b, -half - depth, half + depth, -across, across, -fl - reach, -fl, stack
    ):
        return 1
    s1 = _march(
        g, c[0] - half * a[0], c[1] - half * a[1], c[2] - half * a[2], a[0], a[1], a[2], 2.0 * half
    )
    if s1 < 0.0:
        return 2
    s2 = _march(
        g,
        c[0] + half * a[0],
        c[1] + half * a[1],
        c[2] + half * a[2],
        -a[0],
        -a[1],
        -a[2],
        2.0 * half,
    )
    if s2 < 0.0:
        return 2
    if 2.0 * half - s1 - s2 < min_w:
        return 3
    for q in range(3):
        out[q] = c[q] + (s1 - half) * a[q]
        out[3 + q] = c[q] + (half - s2) * a[q]
    n1 = field_grad(g, out[0], out[1], out[2])
    n2 = field_grad(g, out[3], out[4], out[5])
    for q in range(3):
        out[6 + q] = -n1[q]
        out[9 + q] = -n2[q]
    return 0
