"""The physics check's adapter to the 3D grasp model (:mod:`mabgrasp.mesh`).

The one module of :mod:`mabgrasp.physics` that reads a mesh model's insides
(as :mod:`mabgrasp.physics.simulate` does the planar one's): its mesh (cut
into convex pieces for MuJoCo), its gripper preset, and the pose and friction
draws of its reward kernel. Trial ``i`` of arm ``k`` takes pull index
``start + i`` of arm ``k`` of :func:`mabgrasp.mesh.kernel.pose_draws` under the
plan's seed: the same uncertainty model the plan pulled (object pose in SE(3)
about the centre of mass, gripper pose about the grasp centre, friction),
never a pull the plan saw, with common random numbers for the object pose.
What differs from a pull is the shape: the trial's object is the mesh itself,
of which the shape field the planner sampled is only a belief.
"""

from __future__ import annotations

import numpy as np

from mabgrasp.errors import ConfigError
from mabgrasp.physics.config import TrialConfig
from mabgrasp.physics.mesh_scene import MeshScene, MeshSettings, build_mesh_scene
from mabgrasp.physics.mesh_trial import MeshTrialPose

__all__ = ["ferrari_canny_3d", "is_mesh", "mesh_scene_of", "mesh_trial_poses", "nominal_closure"]


def is_mesh(problem) -> bool:
    """Whether ``problem`` is a 3D (mesh) grasp model."""
    return getattr(problem, "kind", None) == "mesh"


def _quat(r: np.ndarray) -> tuple:
    from mabgrasp.mesh.model import quaternion_wxyz

    return tuple(float(x) for x in quaternion_wxyz(np.asarray(r, np.float64)))


def mesh_scene_of(
    model, cfg: TrialConfig | None = None, settings: MeshSettings | None = None
) -> MeshScene:
    """The compiled scene of a mesh model's object and gripper.

    Parameters
    ----------
    model : MeshGraspModel
    cfg : TrialConfig, optional
    settings : MeshSettings, optional
        Density, force and the decomposition's parameters.
    """
    from mabgrasp.physics.decompose import decompose

    settings = settings or MeshSettings()
    pieces = decompose(model.mesh.vertices, model.mesh.faces, settings.decomposition)
    return build_mesh_scene(pieces, model.gripper, cfg, settings)


def mesh_trial_poses(model, arm: int, n: int, seed: int, start: int) -> list[MeshTrialPose]:
    """The trials' draws of ``arm``: pull indices ``start .. start + n - 1``.

    Parameters
    ----------
    model : MeshGraspModel
    arm, n, seed, start : int

    Returns
    -------
    list of MeshTrialPose
        World frame = the mesh's nominal frame.
    """
    from mabgrasp.mesh.kernel import exp_so3, pose_draws
    from mabgrasp.rng import seed_key

    k = int(arm)
    if not 0 <= k < model.n_arms:
        raise ConfigError(f"arm must be in [0, {model.n_arms}), got {arm!r}")
    kern = model.pack_kernel(seed_key(int(seed)), True)
    arms = np.full(int(n), k, dtype=np.int64)
    pulls = np.arange(int(start), int(start) + int(n), dtype=np.int64)
    draws = pose_draws(kern, arms, pulls)
    com = np.asarray(model.com, np.float64)
    r0 = model.rotation(k)
    c0 = model.candidates.centers[k]
    out = []
    for row in draws:
        ro = exp_so3(row[3], row[4], row[5])
        rg = exp_so3(row[9], row[10], row[11])
        # x_world = Ro (x - com) + com + t: the body frame's origin is where x = 0 goes.
        pos = com + row[0:3] - ro @ com
        out.append(
            MeshTrialPose(
                object_pos=tuple(pos),
                object_quat=_quat(ro),
                hand_pos=tuple(c0 + row[6:9]),
                hand_quat=_quat(rg @ r0),
                mu=float(row[12]),
            )
        )
    return out


def nominal_closure(model) -> np.ndarray:
    """Force closure of every candidate on the nominal object: the mean shape,
    no pose or gripper noise, the friction law's mean (what a planner without
    uncertainty sees).

    Returns
    -------
    (K,) float64
        1.0 in force closure, else 0.0.
    """
    from mabgrasp.mesh.kernel import evaluate_batch
    from mabgrasp.rng import seed_key

    kern = model.pack_kernel(seed_key(0), True)._replace(
        sigma_t=0.0, sigma_r=0.0, sigma_gt=0.0, sigma_gr=0.0, mu_std=0.0, has_field=False
    )
    k = model.n_arms
    out = np.empty(k)
    evaluate_batch(
        np.zeros((1, 2, 2, 2), np.float32),
        np.zeros(k, np.int64),
        np.arange(k, dtype=np.int64),
        np.zeros(k, np.int64),
        kern,
        out,
    )
    return out


def _wrenches(x: np.ndarray, n: np.ndarray, mu: float, torsion: float, com, rho: float):
    """A soft contact's wrench generators ``(f, (x - com) x f / rho)``: 8
    friction-cone edges of unit normal force, and the two torsional moments."""
    t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    out = []
    for th in 2.0 * np.pi * np.arange(8) / 8:
        f = n + mu * (np.cos(th) * t1 + np.sin(th) * t2)
        out.append(np.concatenate([f, np.cross(x - com, f) / rho]))
    for s in (1.0, -1.0):
        out.append(np.concatenate([np.zeros(3), s * mu * torsion * n / rho]))
    return out


def ferrari_canny_3d(model) -> np.ndarray:
    """The Ferrari-Canny epsilon of every candidate on the nominal object.

    The radius of the largest ball about the origin inside the convex hull of
    both contacts' wrench generators (soft contacts at the friction law's mean
    and the model's torsional radius; torques about the centre of mass divided
    by the object's radius, the largest vertex distance from it); 0 when the
    origin is not strictly inside (no force closure).

    Returns
    -------
    (K,) float64
    """
    from scipy.spatial import ConvexHull, QhullError

    cfg = model.config
    com = np.asarray(model.com, np.float64)
    rho = float(np.linalg.norm(model.mesh.vertices - com, axis=1).max())
    c = model.candidates
    eps = np.zeros(model.n_arms)
    for k in range(model.n_arms):
        n = c.normals[k]
        if not (np.linalg.norm(n, axis=1) > 0.5).all():
            continue  # the jaws do not close on the nominal shape
        w = np.array(
            [
                g
                for i in range(2)
                for g in _wrenches(c.contacts[k, i], n[i], cfg.mu_mean, cfg.torsion, com, rho)
            ]
        )
        try:
            off = ConvexHull(w).equations[:, -1]
        except QhullError:
            continue  # a flat hull: the origin is on its boundary at best
        if off.max() < 0:
            eps[k] = float(-off.max())
    return eps
