"""The per-sample reward kernel: force closure on one (shape, pose, approach,
friction) sample (Laskey et al., Eq. 2-3).

Its inputs are one named structure, :class:`RewardKernel`, built by
:func:`pack_reward_kernel` from a grasp problem. The sampler, the fused planning
loop and the benchmarks all pass that structure; adding an uncertainty
parameter means a field here, its packing, and its use in :func:`evaluate_one`.
"""

#: numba cache salt: 5bc312c6d6de6f48 (tools/numba_salt.py)
from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from mabgrasp.models.live import live_reward
from mabgrasp.planar.quality.closure import fc_wrench_scalar
from mabgrasp.planar.quality.contacts import MARCH_STEP, grasp_contacts
from mabgrasp.rng import (
    STREAM_APPROACH,
    STREAM_FRICTION,
    STREAM_POSE,
    hash_counter,
    normal_pair,
    to_unit,
)

#: Friction laws as the kernel codes them (``Uncertainty.friction``).
FRICTION_NORMAL, FRICTION_UNIFORM = 0, 1


class RewardKernel(NamedTuple):
    """Everything :func:`evaluate_one` needs besides the shape grid.

    A numba-compatible named tuple: numba compiles one specialisation for it,
    and fields are read by name.

    Attributes
    ----------
    centers : (K, 2) float64
        Grasp-axis centres (cells).
    angles : (K,) float64
        Axis angles ψ (rad).
    radius : float
        Jaw start distance from the centre (cells).
    key : uint64
        Stream key of the sampler's seed (:func:`mabgrasp.rng.seed_key`).
    crn : bool
        Share the pose sample of pull ``j`` across arms (common random numbers).
    com : (2,) float64
        Rotation centre of the pose perturbation (cells): the centre of mass, or
        the grid centre (``Uncertainty.pose_center``).
    sigma_psi, sigma_y : float
        Approach noise: axis angle (rad) and centre (cells) standard deviations.
    friction : int
        ``FRICTION_NORMAL`` or ``FRICTION_UNIFORM``.
    mu_a, mu_b : float
        Mean and std of the truncated normal, or the bounds of the uniform law.
    pose_sqrt : (3, 3) float64
        ``S`` with ``S S^T`` the covariance of ``(t_x, t_y, φ)``.
    width : float
        Gripper opening (cells): contacts farther apart fail.
    step : float
        Jaw march step (cells).
    """

    centers: np.ndarray
    angles: np.ndarray
    radius: float
    key: np.uint64
    crn: bool
    com: np.ndarray
    sigma_psi: float
    sigma_y: float
    friction: int
    mu_a: float
    mu_b: float
    pose_sqrt: np.ndarray
    width: float
    step: float


def pack_reward_kernel(problem, key: np.uint64, crn: bool) -> RewardKernel:
    """The kernel inputs of a :class:`~mabgrasp.planar.problem.GraspProblem`.

    Parameters
    ----------
    problem : GraspProblem
    key : uint64
        Stream key of the seed.
    crn : bool
        Common random numbers across arms.

    Returns
    -------
    RewardKernel
    """
    u = problem.uncertainty
    cand = problem.candidates
    uniform = u.friction == "uniform"
    return RewardKernel(
        centers=np.ascontiguousarray(cand.centers, dtype=np.float64),
        angles=np.ascontiguousarray(cand.angles, dtype=np.float64),
        radius=float(cand.start_radius),
        key=np.uint64(key),
        crn=bool(crn),
        com=_pose_center(problem),
        sigma_psi=float(u.sigma_psi),
        sigma_y=float(u.sigma_y),
        friction=FRICTION_UNIFORM if uniform else FRICTION_NORMAL,
        mu_a=float(u.mu_low if uniform else u.mu_mean),
        mu_b=float(u.mu_high if uniform else u.sigma_mu),
        pose_sqrt=np.ascontiguousarray(u.pose_sqrt(), dtype=np.float64),
        width=float(problem.jaw_width),
        step=float(MARCH_STEP),
    )


def _pose_center(problem) -> np.ndarray:
    if problem.uncertainty.pose_center == "grid":
        c = (problem.grid_size - 1) / 2.0
        return np.array([c, c], dtype=np.float64)
    return np.ascontiguousarray(problem.com, dtype=np.float64)


@numba.njit(inline="always", cache=True)
def _friction(kern, k, j, z_mu):
    """The friction coefficient of (arm ``k``, pull ``j``)."""
    if kern.friction == FRICTION_UNIFORM:
        u = to_unit(hash_counter(kern.key, STREAM_FRICTION, k, j, 0))
        return kern.mu_a + (kern.mu_b - kern.mu_a) * u
    mu0 = kern.mu_a
    s_mu = kern.mu_b
    mu = mu0 + s_mu * z_mu
    extra = 2
    # Truncated normal by rejection: draws below 0 are redrawn from further
    # counters of the same (arm, pull), so the law is N(mu0, s_mu) given mu >= 0.
    while mu < 0.0 and extra < 64:
        z_a, z_b = normal_pair(kern.key, STREAM_APPROACH, k, j, extra)
        mu = mu0 + s_mu * z_a
        if mu < 0.0:
            mu = mu0 + s_mu * z_b
        extra += 1
    return max(mu, 0.0)


@numba.njit(inline="always", cache=True)
def _perturbation(kern, k, j):
    """The sampled grasp and pose of (arm ``k``, pull ``j``): axis angle ψ,
    centre ``(y_x, y_y)``, translation ``(t_x, t_y)``, rotation φ, friction μ."""
    z_psi, z_mu = normal_pair(kern.key, STREAM_APPROACH, k, j, 0)
    z_yx, z_yy = normal_pair(kern.key, STREAM_APPROACH, k, j, 1)
    pose_i = 0 if kern.crn else k + 1
    z_phi, z_tx = normal_pair(kern.key, STREAM_POSE, pose_i, j, 0)
    z_ty, _ = normal_pair(kern.key, STREAM_POSE, pose_i, j, 1)
    mu = _friction(kern, k, j, z_mu)
    psi = kern.angles[k] + kern.sigma_psi * z_psi
    yx = kern.centers[k, 0] + kern.sigma_y * z_yx
    yy = kern.centers[k, 1] + kern.sigma_y * z_yy
    s = kern.pose_sqrt
    tx = s[0, 0] * z_tx + s[0, 1] * z_ty + s[0, 2] * z_phi
    ty = s[1, 0] * z_tx + s[1, 1] * z_ty + s[1, 2] * z_phi
    phi = s[2, 0] * z_tx + s[2, 1] * z_ty + s[2, 2] * z_phi
    return psi, yx, yy, tx, ty, phi, mu


@numba.njit(cache=True)
def perturbations(kern, arms, pulls):
    """:func:`_perturbation` of each (arm, pull) pair, for checks of the laws.

    Returns
    -------
    (n, 7) float64
        ψ, y_x, y_y, t_x, t_y, φ, μ per entry.
    """
    out = np.empty((arms.shape[0], 7))
    for e in range(arms.shape[0]):
        out[e] = _perturbation(kern, arms[e], pulls[e])
    return out


@numba.njit(cache=True)
def evaluate_one(grid, k, j, kern):
    """The reward of (arm ``k``, pull ``j``) on SDF ``grid``.

    Parameters
    ----------
    grid : (M, M) float
        A sampled SDF grid (``grid[y, x]``, cells).
    k, j : int
        Arm and pull index: the draws are the counter-based normals of
        ``(kern.key, stream, k, j)``.
    kern : RewardKernel

    Returns
    -------
    int
        1 where force closure held, else 0.
    """
    psi, yx, yy, tx, ty, phi, mu = _perturbation(kern, k, j)
    # The object moved by rotation phi about com then translation t; express
    # the grasp in the object's frame instead of moving the grid.
    com = kern.com
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    qx = yx - com[0] - tx
    qy = yy - com[1] - ty
    ox = cphi * qx + sphi * qy + com[0]
    oy = -sphi * qx + cphi * qy + com[1]
    r = grasp_contacts(grid, ox, oy, psi - phi, kern.radius, kern.step)
    if not r[0]:
        return 0
    dx = r[5] - r[1]
    dy = r[6] - r[2]
    if dx * dx + dy * dy > kern.width * kern.width:
        return 0
    return 1 if fc_wrench_scalar(r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], mu) else 0


@numba.njit(cache=True)
def evaluate_batch(grids, slots, arms, pulls, kern, out):
    """Force-closure reward of one fresh (pose, approach, friction) sample per entry.

    Parameters
    ----------
    grids : (S, M, M) float
        Sampled SDF grids; entry ``e`` uses ``grids[slots[e]]``.
    slots : (n,) int64
    arms, pulls : (n,) int64
        Arm ``k`` and pull index ``j`` of each entry.
    kern : RewardKernel
    out : (n,) uint8
        Rewards (written).
    """
    for e in range(arms.shape[0]):
        out[e] = evaluate_one(grids[slots[e]], arms[e], pulls[e], kern)


class LiveInputs(NamedTuple):
    """The planar sampler's live rewards (:meth:`RewardSampler.live_rewards`),
    registered with :data:`mabgrasp.models.live.live_reward`.

    Attributes
    ----------
    grids : (S, M, M) float32
        The sampler's cached SDF grids; pull index ``j`` uses ``grids[j]``.
    have : (S,) bool
        Which of them are sampled.
    kern : RewardKernel
    """

    grids: np.ndarray
    have: np.ndarray
    kern: RewardKernel


@numba.njit(cache=True)
def live_reward_of(inputs, k, j):
    """The reward of (arm ``k``, pull ``j``) on its cached shape grid, or -1 if
    that grid is not sampled yet."""
    if j >= inputs.have.shape[0] or not inputs.have[j]:
        return -1
    return evaluate_one(inputs.grids[j], k, j, inputs.kern)


live_reward.register(LiveInputs, live_reward_of)
