"""Force closure of two hard point contacts with Coulomb friction in the plane.

Two tests that must agree:

* the wrench-hull test of the paper (Laskey et al., Sec. III, after Ferrari &
  Canny 1992 and Murray, Li & Sastry 1994, Ch. 5): each contact contributes the
  two edge forces of its friction cone, each force the wrench
  ``(f_x, f_y, τ)``; the grasp is in force closure iff the origin lies strictly
  inside the convex hull of the four wrenches;
* the closed-form antipodal test (Nguyen, "Constructing force-closure grasps",
  1988): the segment ``c1 c2`` lies strictly inside both friction cones, in the
  squeezing sense (each contact pushes towards the other, what a parallel-jaw
  gripper does) or the expanding sense (each pushes away from the other).

Both are written once as scalar ``numba`` kernels (used inside the reward
sampler) and broadcast over arrays by ``numba.vectorize``.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np

#: Relative tolerance of the "strictly inside" tests.
_STRICT = 1e-9


@numba.njit(cache=True)
def _edge_wrenches(cx, cy, nx, ny, mu, rx, ry, inv_len):
    """The two friction-cone edge wrenches of one contact (inward forces)."""
    ux, uy = -nx, -ny
    tx, ty = -uy, ux
    fax, fay = ux + mu * tx, uy + mu * ty
    fbx, fby = ux - mu * tx, uy - mu * ty
    px, py = (cx - rx) * inv_len, (cy - ry) * inv_len
    return fax, fay, px * fay - py * fax, fbx, fby, px * fby - py * fbx


@numba.njit(cache=True)
def fc_wrench_scalar(c1x, c1y, n1x, n1y, c2x, c2y, n2x, n2y, mu) -> bool:
    """Wrench-hull force closure for one contact pair (see module docstring)."""
    if not mu > 0.0:
        return False
    dx, dy = c2x - c1x, c2y - c1y
    length = math.sqrt(dx * dx + dy * dy)
    if length < 1e-12:
        return False
    # Torques about the midpoint, divided by the contact distance: the choice of
    # reference point and scale does not change the answer, only the conditioning.
    rx, ry = 0.5 * (c1x + c2x), 0.5 * (c1y + c2y)
    inv = 1.0 / length
    a0, a1, a2, b0, b1, b2 = _edge_wrenches(c1x, c1y, n1x, n1y, mu, rx, ry, inv)
    c0, c1, c2, d0, d1, d2 = _edge_wrenches(c2x, c2y, n2x, n2y, mu, rx, ry, inv)
    # Barycentric coordinates of the origin in the tetrahedron (a, b, c, d):
    # solve [a-d, b-d, c-d] l = -d by Cramer's rule.
    e0, e1, e2 = a0 - d0, a1 - d1, a2 - d2
    f0, f1, f2 = b0 - d0, b1 - d1, b2 - d2
    g0, g1, g2 = c0 - d0, c1 - d1, c2 - d2
    h0, h1, h2 = -d0, -d1, -d2
    det = e0 * (f1 * g2 - f2 * g1) - f0 * (e1 * g2 - e2 * g1) + g0 * (e1 * f2 - e2 * f1)
    scale = (abs(e0) + abs(e1) + abs(e2)) * (abs(f0) + abs(f1) + abs(f2))
    scale *= abs(g0) + abs(g1) + abs(g2)
    if abs(det) <= _STRICT * scale:
        return False
    la = (h0 * (f1 * g2 - f2 * g1) - f0 * (h1 * g2 - h2 * g1) + g0 * (h1 * f2 - h2 * f1)) / det
    lb = (e0 * (h1 * g2 - h2 * g1) - h0 * (e1 * g2 - e2 * g1) + g0 * (e1 * h2 - e2 * h1)) / det
    lc = (e0 * (f1 * h2 - f2 * h1) - f0 * (e1 * h2 - e2 * h1) + h0 * (e1 * f2 - e2 * f1)) / det
    ld = 1.0 - la - lb - lc
    return la > _STRICT and lb > _STRICT and lc > _STRICT and ld > _STRICT


@numba.njit(cache=True)
def fc_antipodal_scalar(c1x, c1y, n1x, n1y, c2x, c2y, n2x, n2y, mu) -> bool:
    """Closed-form antipodal test for one contact pair (see module docstring)."""
    if not mu > 0.0:
        return False
    dx, dy = c2x - c1x, c2y - c1y
    length = math.sqrt(dx * dx + dy * dy)
    if length < 1e-12:
        return False
    ux, uy = dx / length, dy / length
    cos_cone = 1.0 / math.sqrt(1.0 + mu * mu)
    in1 = -(n1x * ux + n1y * uy) / math.sqrt(n1x * n1x + n1y * n1y)
    in2 = (n2x * ux + n2y * uy) / math.sqrt(n2x * n2x + n2y * n2y)
    # Squeezing (f1 along +u, f2 along -u) or expanding (the reverse): both
    # balance, and the wrench test accepts both.
    squeeze = in1 > cos_cone and in2 > cos_cone
    expand = -in1 > cos_cone and -in2 > cos_cone
    return squeeze or expand


@functools.cache
def _ufunc(kind: str):
    """The broadcasting ufunc of one test, built on first use: building it
    compiles (or loads) eagerly, which would cost every import ~0.3 s."""
    scalar = fc_wrench_scalar if kind == "wrench" else fc_antipodal_scalar
    return numba.vectorize(["b1(f8, f8, f8, f8, f8, f8, f8, f8, f8)"], cache=True)(
        scalar.py_func)


def _split(c1, n1, c2, n2, mu):
    arrays = [np.asarray(a, dtype=np.float64) for a in (c1, n1, c2, n2)]
    for name, a in zip(("c1", "n1", "c2", "n2"), arrays, strict=True):
        if a.shape[-1:] != (2,):
            raise ValueError(f"{name} must have shape (..., 2), got {a.shape}")
    mu = np.asarray(mu, dtype=np.float64)
    parts = []
    for a in arrays:
        parts += [a[..., 0], a[..., 1]]
    return parts, mu


def force_closure(c1, n1, c2, n2, mu) -> np.ndarray:
    """Wrench-hull force closure of two frictional point contacts.

    Parameters
    ----------
    c1, c2 : (..., 2) float
        Contact points.
    n1, n2 : (..., 2) float
        Outward unit surface normals at the contacts.
    mu : (...,) float
        Coulomb friction coefficients (``<= 0`` is never in force closure).

    Returns
    -------
    (...,) bool
        True where the origin is strictly inside the convex hull of the four
        friction-cone edge wrenches.
    """
    (a, b, c, d, e, f, g, h), mu = _split(c1, n1, c2, n2, mu)
    return _ufunc("wrench")(a, b, c, d, e, f, g, h, mu)


def antipodal(c1, n1, c2, n2, mu) -> np.ndarray:
    """Closed-form antipodal force-closure test (Nguyen 1988).

    Same arguments and result as :func:`force_closure`: True where the segment
    ``c1 c2`` lies strictly inside both friction cones, squeezing or expanding.
    """
    (a, b, c, d, e, f, g, h), mu = _split(c1, n1, c2, n2, mu)
    return _ufunc("antipodal")(a, b, c, d, e, f, g, h, mu)
