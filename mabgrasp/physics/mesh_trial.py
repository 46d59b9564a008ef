"""One physical trial of a 3D grasp: close (gravity off), lift 10 cm, shake, check.

The phases (durations from :class:`~mabgrasp.physics.config.TrialConfig`,
the force from :class:`~mabgrasp.physics.mesh_scene.MeshSettings`):

1. open check: with the pads fully open, the object must not touch the hand:
   touching a pad or a finger is ``"too_wide"`` (the object does not fit
   between the open fingers there), touching the palm only ``"blocked"`` (the
   fingers are too short for this approach); then the approach: the open hand
   is swept back along its approach, in steps of :data:`APPROACH_STEP`, until
   it is clear of the object's bounding sphere, and touching the object
   anywhere on that path is ``"approach"`` (a robot's hand comes in along its
   approach, as the grasp model's check of the hand's path assumes);
2. close, gravity off: the servo's target is fully closed, so the pads close
   at ``close_speed`` and squeeze with ``grip_force`` once they touch, for the
   time to close from the full opening plus 0.2 s; then both pads must touch
   the object (else ``"missed"``, or ``"squeezed_out"`` if a pad met it);
3. gravity on; lift ``lift_height`` in ``lift_time`` (cosine profile): held if
   both pads touch the object and it rose at least half the lift (else
   ``"dropped"``);
4. shake: one period of ``A (1 - cos 2 pi f t) / 2`` along world x, then y,
   then z, as in the planar trial; hold 0.1 s; held again (else ``"shaken_out"``).

A trial that goes numerically wrong is ``"unstable"``, as in
:mod:`mabgrasp.physics.trial`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mabgrasp.errors import ConfigError, check_real
from mabgrasp.physics.engine import require_mujoco
from mabgrasp.physics.mesh_scene import MeshScene
from mabgrasp.physics.trial import TrialOutcome, _Runner, lift_and_shake

__all__ = ["MeshTrialPose", "run_mesh_trial"]

#: Gravity (m/s^2) once the pads have closed.
GRAVITY = 9.81
#: Spacing (m) of the approach check's hand positions: under the palm's and
#: the fingers' depth along the approach, so the positions' hands overlap and
#: cover the swept volume.
APPROACH_STEP = 0.01


@dataclass(frozen=True)
class MeshTrialPose:
    """Where one mesh trial puts the object and the gripper (world = the mesh's
    nominal frame; metres; quaternions ``[w, x, y, z]``).

    Attributes
    ----------
    object_pos : (3,) float
        Position of the object frame's origin.
    object_quat : (4,) float
        Its orientation.
    hand_pos : (3,) float
        Grasp centre (midway between the pads).
    hand_quat : (4,) float
        Gripper orientation: its ``x`` the closing axis, ``y`` the approach.
    mu : float
        Pad-object friction coefficient.
    """

    object_pos: tuple
    object_quat: tuple
    hand_pos: tuple
    hand_quat: tuple
    mu: float

    def __post_init__(self) -> None:
        for name, n in (("object_pos", 3), ("object_quat", 4), ("hand_pos", 3), ("hand_quat", 4)):
            v = np.asarray(getattr(self, name), dtype=np.float64).ravel()
            if v.shape != (n,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{name} must be {n} finite numbers, got {getattr(self, name)!r}")
            if n == 4:
                norm = float(np.linalg.norm(v))
                if norm < 1e-9:
                    raise ConfigError(f"{name} must not be zero")
                v = v / norm
            object.__setattr__(self, name, tuple(float(x) for x in v))
        object.__setattr__(self, "mu", check_real("mu", self.mu, 0.0))


def _contacts(scene: MeshScene) -> tuple[bool, bool]:
    """Whether the object touches a pad or finger, and whether it touches the palm."""
    d = scene.data
    n = d.ncon
    if not n:
        return False, False
    g = d.contact.geom[:n]
    obj = np.isin(g, scene.object_geoms)
    palm = int(scene.hand_geoms[0]) if scene.hand_geoms.size else -1
    fingers = np.array([*scene.pads, *scene.hand_geoms[1:]], np.int64)
    near = d.contact.dist[:n] < -1e-4
    hit_f = np.isin(g, fingers)
    hit_p = g == palm
    f = bool(np.any(near & ((hit_f[:, 0] & obj[:, 1]) | (hit_f[:, 1] & obj[:, 0]))))
    p = bool(np.any(near & ((hit_p[:, 0] & obj[:, 1]) | (hit_p[:, 1] & obj[:, 0]))))
    return f, p


def _approach_blocked(scene: MeshScene, hand: np.ndarray, quat) -> bool:
    """Whether the open hand, moved back along its approach from ``hand`` (the
    grasp pose) until clear of the object's bounding sphere, touches the object
    on the way (the object held still: a kinematic sweep). Leaves the hand at
    the grasp pose."""
    mj = require_mujoco()
    m, d = scene.model, scene.data
    r = np.empty(9)
    mj.mju_quat2Mat(r, np.asarray(quat, dtype=np.float64))
    approach = r.reshape(3, 3)[:, 1]
    geoms = np.asarray(scene.object_geoms, dtype=np.int64)
    reach = float(np.max(np.linalg.norm(d.geom_xpos[geoms] - hand, axis=1) + m.geom_rbound[geoms]))
    tip = 0.5 * float(scene.gripper.pad_height)
    b = scene.hand_qpos
    blocked = False
    for k in range(1, int(math.ceil((reach + tip) / APPROACH_STEP)) + 1):
        pos = hand - k * APPROACH_STEP * approach
        d.qpos[b : b + 3] = pos
        d.mocap_pos[0] = pos
        mj.mj_forward(m, d)
        fingers, palm = _contacts(scene)
        if fingers or palm:
            blocked = True
            break
    d.qpos[b : b + 3] = hand
    d.mocap_pos[0] = hand
    mj.mj_forward(m, d)
    return blocked


def run_mesh_trial(
    scene: MeshScene, pose: MeshTrialPose, *, record_every: int | None = None
) -> tuple[TrialOutcome, list]:
    """Run one mesh trial in ``scene`` (reset first, so trials do not depend on order).

    Parameters
    ----------
    scene : MeshScene
    pose : MeshTrialPose
    record_every : int, optional
        Keep ``(phase, t, qpos, hand position)`` every this many steps.

    Returns
    -------
    TrialOutcome, list
        The outcome and the recorded frames (empty unless ``record_every``).
    """
    mj = require_mujoco()
    m, d, cfg, g = scene.model, scene.data, scene.cfg, scene.gripper
    mj.mj_resetData(m, d)
    m.opt.gravity[:] = 0.0
    a = scene.object_qpos
    d.qpos[a : a + 3] = pose.object_pos
    d.qpos[a + 3 : a + 7] = pose.object_quat
    q_open = g.max_width / 2 + g.pad_depth / 2
    for j in scene.pad_joints:
        d.qpos[m.jnt_qposadr[j]] = q_open
    hand = np.asarray(pose.hand_pos, dtype=np.float64)
    d.mocap_pos[0] = hand
    d.mocap_quat[0] = pose.hand_quat
    b = scene.hand_qpos
    d.qpos[b : b + 3] = hand
    d.qpos[b + 3 : b + 7] = pose.hand_quat
    # The fingers and palm are of the pads' material: one coefficient on the hand.
    m.geom_friction[[*scene.pads, *scene.hand_geoms], 0] = max(float(pose.mu), 0.0)
    d.ctrl[0] = q_open
    mj.mj_forward(m, d)
    run = _Runner(scene, record_every)
    run.phase = "close"
    z_rest = float(d.xipos[scene.object_body][2])

    def outcome(ok: bool, reason: str) -> tuple[TrialOutcome, list]:
        z = float(d.xipos[scene.object_body][2])
        lifted = z - z_rest if math.isfinite(z) else math.nan
        return TrialOutcome(ok, reason, float(g.max_width), run.t, lifted), run.frames

    fingers, palm = _contacts(scene)
    if fingers:
        return outcome(False, "too_wide")
    if palm:
        return outcome(False, "blocked")
    if _approach_blocked(scene, hand, pose.hand_quat):
        return outcome(False, "approach")
    dt = m.opt.timestep
    d.ctrl[0] = -q_open
    touched = False
    for i in range(int(round((g.max_width / 2 / cfg.close_speed + 0.2) / dt))):
        run.step()
        if not touched and i % 10 == 0:
            touched = run.any_pad_touching()
    if run.unstable():
        return outcome(False, "unstable")
    if not run.pads_touching():
        return outcome(False, "squeezed_out" if touched or run.any_pad_touching() else "missed")
    z_rest = float(d.xipos[scene.object_body][2])

    def fell() -> bool:
        # No table: a lost object falls freely, which is not an instability.
        z = float(d.xipos[scene.object_body][2])
        return math.isfinite(z) and z < z_rest - 0.5 * cfg.lift_height and not run.pads_touching()

    m.opt.gravity[:] = (0.0, 0.0, -GRAVITY)
    return lift_and_shake(run, scene, hand, z_rest, outcome, fell)
