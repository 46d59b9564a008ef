"""The 3D reward kernel: one (shape, object pose, gripper pose, friction)
sample of a parallel-jaw grasp, scored by force closure.

The inputs are one named structure, :class:`MeshKernel` (as the planar
``RewardKernel``), and every draw is a counter-based normal of
:mod:`mabgrasp.rng` keyed by ``(seed, stream, i, j, n)``, so the reward of the
``j``-th pull of arm ``k`` is a pure function of ``(seed, k, j)``:

- object pose, ``STREAM_POSE`` at ``i = 0`` (common random numbers) or ``k + 1``:
  translation ``t ~ N(0, sigma_t^2 I)`` and rotation ``exp([w]_x)`` with
  ``w ~ N(0, sigma_r^2 I)`` (the exponential map, Rodrigues' formula) about the
  centre of mass;
- gripper pose, ``STREAM_APPROACH`` at ``i = k``: the same law with
  ``sigma_grasp_t``, ``sigma_grasp_r`` about the grasp centre;
- friction, ``STREAM_FRICTION`` at ``i = k``: ``N(mu_mean, mu_std)`` truncated at 0
  by redrawing from further counters;
- shape: the perturbation grid of the pull's shape sample, chosen by the caller
  (:mod:`mabgrasp.mesh.sampler`).

The grasp is moved into the object's frame by the inverse pose (the same as
moving the object), the jaws close (:mod:`mabgrasp.mesh.jaws`) and the contacts
are tested for force closure (:mod:`mabgrasp.mesh.closure`).
"""

#: numba cache salt: 06533584420c700a (tools/numba_salt.py)
from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from mabgrasp.mesh.closure import fc_lp_into, fc_nguyen, scratch
from mabgrasp.mesh.jaws import Surface, close_jaws
from mabgrasp.rng import STREAM_APPROACH, STREAM_FRICTION, STREAM_POSE
from mabgrasp.rng import normal_pair as _inlined_normal_pair

__all__ = [
    "CLOSURE_LP",
    "CLOSURE_NGUYEN",
    "MeshKernel",
    "evaluate_batch",
    "exp_so3",
    "exp_so3_into",
    "pose_draws",
    "simulate_batch",
]

CLOSURE_LP, CLOSURE_NGUYEN = 0, 1


class MeshKernel(NamedTuple):
    """Everything a pull needs besides the shape perturbation grid.

    Attributes
    ----------
    sdf : (nx, ny, nz) float32
        Mean signed distance (m).
    origin : (3,) float64
        Node ``(0, 0, 0)`` (m).
    cell : float
        Node spacing (m).
    hi : (3,) float64
        Far corner of the grid (m).
    has_field : bool
        Shape uncertainty on (perturbation grids are added).
    f_origin : (3,) float64
        Node ``(0, 0, 0)`` of the perturbation grids (m).
    f_cell : float
        Their node spacing (m).
    centers, axes, approaches : (K, 3) float64
        Grasp centres (m), unit closing axes and unit approaches.
    key : uint64
        Stream key of the seed.
    crn : bool
        Share the object-pose sample of pull ``j`` across arms.
    com : (3,) float64
        Centre of the object-pose rotation (m).
    sigma_t, sigma_r, sigma_gt, sigma_gr : float
        Object and gripper pose noise (m, rad).
    mu_mean, mu_std : float
        Friction law.
    grip : (7,) float64
        ``half_open, min_width, pad_width, pad_height, finger_length, reach,
        pad_depth`` (m), as :func:`~mabgrasp.mesh.jaws.close_jaws` reads them.
    facets : int
        Friction-cone facets.
    torsion : float
        Soft-finger torsional radius (m).
    closure : int
        ``CLOSURE_LP`` or ``CLOSURE_NGUYEN``.
    """

    sdf: np.ndarray
    origin: np.ndarray
    cell: float
    hi: np.ndarray
    has_field: bool
    f_origin: np.ndarray
    f_cell: float
    centers: np.ndarray
    axes: np.ndarray
    approaches: np.ndarray
    key: np.uint64
    crn: bool
    com: np.ndarray
    sigma_t: float
    sigma_r: float
    sigma_gt: float
    sigma_gr: float
    mu_mean: float
    mu_std: float
    grip: np.ndarray
    facets: int
    torsion: float
    closure: int


#: A called (not IR-inlined) copy of the counter normals, of one signature:
#: inlined at the pose draws' eight call sites, or compiled for each call
#: site's literal argument types, it cost ~2.5-3.5 s of the first compile.
#: The same arithmetic, so the same draws.
normal_pair = numba.njit("UniTuple(float64, 2)(uint64, int64, int64, int64, int64)", cache=True)(
    _inlined_normal_pair.py_func
)


@numba.njit(cache=True)
def exp_so3_into(wx, wy, wz, r):
    """Write the rotation ``exp([w]_x)`` (Rodrigues' formula) into ``r`` (3, 3)."""
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    for i in range(3):
        for j in range(3):
            r[i, j] = 1.0 if i == j else 0.0
    if th < 1e-12:
        return
    kx, ky, kz = wx / th, wy / th, wz / th
    s, c = math.sin(th), 1.0 - math.cos(th)
    r[0, 0] -= c * (ky * ky + kz * kz)
    r[1, 1] -= c * (kx * kx + kz * kz)
    r[2, 2] -= c * (kx * kx + ky * ky)
    r[0, 1] += c * kx * ky - s * kz
    r[1, 0] += c * kx * ky + s * kz
    r[0, 2] += c * kx * kz + s * ky
    r[2, 0] += c * kx * kz - s * ky
    r[1, 2] += c * ky * kz - s * kx
    r[2, 1] += c * ky * kz + s * kx


@numba.njit(cache=True)
def exp_so3(wx, wy, wz):
    """The rotation ``exp([w]_x)``, (3, 3)."""
    r = np.empty((3, 3))
    exp_so3_into(wx, wy, wz, r)
    return r


@numba.njit(cache=True)
def _friction(kern, k, j):
    z, _ = normal_pair(kern.key, STREAM_FRICTION, k, j, 0)
    mu = kern.mu_mean + kern.mu_std * z
    n = 1
    # Truncated normal by rejection on further counters of the same (arm, pull).
    while mu < 0.0 and n < 64:
        z, _ = normal_pair(kern.key, STREAM_FRICTION, k, j, n)
        mu = kern.mu_mean + kern.mu_std * z
        n += 1
    return max(mu, 0.0)


@numba.njit(cache=True)
def _draws(kern, k, j):
    """The standard normals of pull ``j`` of arm ``k``: object translation
    ``t`` and rotation ``w``, gripper translation ``g`` and rotation ``r`` (three
    each, unscaled), then the friction coefficient ``mu`` (drawn)."""
    pose_i = 0 if kern.crn else k + 1
    t0, t1 = normal_pair(kern.key, STREAM_POSE, pose_i, j, 0)
    t2, w0 = normal_pair(kern.key, STREAM_POSE, pose_i, j, 1)
    w1, w2 = normal_pair(kern.key, STREAM_POSE, pose_i, j, 2)
    g0, g1 = normal_pair(kern.key, STREAM_APPROACH, k, j, 0)
    g2, r0 = normal_pair(kern.key, STREAM_APPROACH, k, j, 1)
    r1, r2 = normal_pair(kern.key, STREAM_APPROACH, k, j, 2)
    mu = _friction(kern, k, j)
    return t0, t1, t2, w0, w1, w2, g0, g1, g2, r0, r1, r2, mu


@numba.njit(cache=True)
def pose_draws(kern, arms, pulls):
    """The pose and friction draws of each (arm, pull), as the reward uses them.

    Parameters
    ----------
    kern : MeshKernel
    arms, pulls : (n,) int64

    Returns
    -------
    (n, 13) float64
        Per row: object translation (3, m) and rotation vector (3, rad; the
        rotation ``exp([w]_x)`` about ``kern.com``), gripper translation (3, m)
        and rotation vector (3, rad; about the grasp centre), friction ``mu``;
        all scaled by the kernel's sigmas.
    """
    n = arms.shape[0]
    out = np.empty((n, 13))
    for e in range(n):
        d = _draws(kern, arms[e], pulls[e])
        for i in range(3):
            out[e, i] = kern.sigma_t * d[i]
            out[e, 3 + i] = kern.sigma_r * d[3 + i]
            out[e, 6 + i] = kern.sigma_gt * d[6 + i]
            out[e, 9 + i] = kern.sigma_gr * d[9 + i]
        out[e, 12] = d[12]
    return out


@numba.njit(cache=True)
def _simulate(delta, k, j, kern, out, rot):
    """Close the jaws of (arm ``k``, pull ``j``); contacts into ``out`` (12,),
    in the object's frame; ``rot`` (2, 3, 3) and ``out`` are scratch. Returns
    the :func:`~mabgrasp.mesh.jaws.close_jaws` status and ``mu``."""
    t0, t1, t2, w0, w1, w2, g0, g1, g2, r0, r1, r2, mu = _draws(kern, k, j)
    ro, rg = rot[0], rot[1]
    exp_so3_into(kern.sigma_r * w0, kern.sigma_r * w1, kern.sigma_r * w2, ro)
    exp_so3_into(kern.sigma_gr * r0, kern.sigma_gr * r1, kern.sigma_gr * r2, rg)
    ca = kern.centers[k]
    aa = kern.axes[k]
    ba = kern.approaches[k]
    # Gripper pose about the grasp centre, then the object's inverse pose:
    # c = Ro^T (c' - com - t) + com, a = Ro^T Rg a0, b = Ro^T Rg b0.
    q0 = ca[0] + kern.sigma_gt * g0 - kern.com[0] - kern.sigma_t * t0
    q1 = ca[1] + kern.sigma_gt * g1 - kern.com[1] - kern.sigma_t * t1
    q2 = ca[2] + kern.sigma_gt * g2 - kern.com[2] - kern.sigma_t * t2
    cab = out[0:9]
    for i in range(3):
        cab[i] = ro[0, i] * q0 + ro[1, i] * q1 + ro[2, i] * q2 + kern.com[i]
    for i in range(3):
        ga0 = rg[0, 0] * aa[0] + rg[0, 1] * aa[1] + rg[0, 2] * aa[2]
        ga1 = rg[1, 0] * aa[0] + rg[1, 1] * aa[1] + rg[1, 2] * aa[2]
        ga2 = rg[2, 0] * aa[0] + rg[2, 1] * aa[1] + rg[2, 2] * aa[2]
        cab[3 + i] = ro[0, i] * ga0 + ro[1, i] * ga1 + ro[2, i] * ga2
        gb0 = rg[0, 0] * ba[0] + rg[0, 1] * ba[1] + rg[0, 2] * ba[2]
        gb1 = rg[1, 0] * ba[0] + rg[1, 1] * ba[1] + rg[1, 2] * ba[2]
        gb2 = rg[2, 0] * ba[0] + rg[2, 1] * ba[1] + rg[2, 2] * ba[2]
        cab[6 + i] = ro[0, i] * gb0 + ro[1, i] * gb1 + ro[2, i] * gb2
    g = Surface(
        kern.sdf,
        kern.origin,
        kern.cell,
        1.0 / kern.cell,
        kern.hi,
        kern.has_field,
        delta,
        kern.f_origin,
        1.0 / kern.f_cell,
    )
    c0, c1, c2 = cab[0], cab[1], cab[2]
    a0, a1, a2 = cab[3], cab[4], cab[5]
    b0, b1, b2 = cab[6], cab[7], cab[8]
    status = close_jaws(g, kern.grip, c0, c1, c2, a0, a1, a2, b0, b1, b2, out)
    return status, mu


@numba.njit(cache=True)
def evaluate_batch(deltas, slots, arms, pulls, kern, out):
    """Rewards of (``arms[e]``, ``pulls[e]``) on perturbation ``deltas[slots[e]]``.

    Parameters
    ----------
    deltas : (S, cx, cy, cz) float32
        Shape perturbation grids (any one grid if ``kern.has_field`` is off).
    slots : (n,) int64
    arms, pulls : (n,) int64
    kern : MeshKernel
    out : (n,) float64
        Receives 1.0 (force closure) or 0.0.
    """
    buf = np.empty(12)
    rot = np.empty((2, 3, 3))
    w, tab, basis = scratch(kern.facets)
    # The reward is written out here, not in a function of its own: numba
    # optimises a caller with its callees linked in, so each extra level of
    # the kernel's call chain cost ~1.3 s of the first compile.
    for e in range(arms.shape[0]):
        status, mu = _simulate(deltas[slots[e]], arms[e], pulls[e], kern, buf, rot)
        if status != 0:
            ok = False
        elif kern.closure == CLOSURE_NGUYEN:
            ok = fc_nguyen(buf[0:3], buf[6:9], buf[3:6], buf[9:12], mu)
        else:
            ok = fc_lp_into(
                buf[0:3],
                buf[6:9],
                buf[3:6],
                buf[9:12],
                mu,
                kern.facets,
                kern.torsion,
                w,
                tab,
                basis,
            )
        out[e] = 1.0 if ok else 0.0


@numba.njit(cache=True)
def simulate_batch(deltas, slots, arms, pulls, kern):
    """Jaw closing of each (arm, pull), for tests and output.

    Returns
    -------
    status : (n,) int64
        :func:`~mabgrasp.mesh.jaws.close_jaws` codes (0 closed).
    geometry : (n, 12) float64
        Contacts ``x1, x2`` (m) and inward normals ``n1, n2``, object frame.
    mu : (n,) float64
        Sampled friction.
    """
    n = arms.shape[0]
    status = np.empty(n, np.int64)
    geo = np.zeros((n, 12))
    mus = np.empty(n)
    rot = np.empty((2, 3, 3))
    for e in range(n):
        s, mu = _simulate(deltas[slots[e]], arms[e], pulls[e], kern, geo[e], rot)
        status[e] = s
        mus[e] = mu
    return status, geo, mus
