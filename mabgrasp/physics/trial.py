"""One physical trial: place, close, lift 10 cm, shake, check the object is held.

The phases (durations from :class:`~mabgrasp.physics.config.TrialConfig`):

1. settle (0.05 s): the object rests on the table, the pads are open;
2. close: the servo's target is the fully closed position, so the pads close at
   ``close_speed`` and squeeze with ``grip_force`` once they touch; it lasts
   the time to close from the start opening plus 0.2 s;
3. lift: the hand rises ``lift_height`` in ``lift_time`` (cosine profile);
4. shake: one period of ``A (1 - cos 2 pi f t) / 2`` along world x, then y, then z;
5. hold (0.1 s), then the check: both pads touch the object and its centre of
   mass has risen at least half the lift.

Failure reasons: ``too_wide`` (the object is wider along the axis than the
pads open about the gripper's centre), ``missed`` (after the close no pad
touches the object: the axis passed beside it), ``squeezed_out`` (a pad met the
object but the close ended without both on it: pushed out of a non-antipodal
pinch), ``dropped`` (not held after the lift), ``shaken_out`` (lost in the shake).

A trial that goes numerically wrong (NaN state, MuJoCo's bad-acceleration
warning and reset, a penetration deeper than 5 mm, the object flung faster
than 20 m/s) is a failure with reason ``"unstable"``, never an exception.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mabgrasp.errors import ConfigError, check_real
from mabgrasp.physics.engine import require_mujoco
from mabgrasp.physics.scene import Scene

#: Failure reasons, besides ``"held"`` for a success.
REASONS = (
    "held",
    "too_wide",
    "blocked",
    "approach",
    "missed",
    "squeezed_out",
    "dropped",
    "shaken_out",
    "unstable",
)
#: Steps between the close phase's contact checks (what tells a miss from a squeeze-out).
_CHECK_EVERY = 10

#: Clearance (m) between the start opening and the object's extent along the axis.
_CLEARANCE = 0.003
#: Penetration (m) and object speed (m/s) beyond which a trial counts as unstable.
_MAX_PENETRATION = 0.005
_MAX_SPEED = 20.0


@dataclass(frozen=True)
class TrialPose:
    """Where one trial puts the object and the gripper (world frame, metres, radians).

    Attributes
    ----------
    object_xy : (2,) float
        Position of the object frame's origin on the table.
    object_yaw : float
        Object rotation about the vertical.
    grasp_xy : (2,) float
        Centre of the gripper (midway between the pads).
    grasp_yaw : float
        Direction of the closing axis.
    mu : float
        Pad-object friction coefficient.
    """

    object_xy: tuple
    object_yaw: float
    grasp_xy: tuple
    grasp_yaw: float
    mu: float

    def __post_init__(self) -> None:
        for name in ("object_xy", "grasp_xy"):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(float(x)) for x in v):
                raise ConfigError(f"{name} must be two finite numbers (m), got {v!r}")
        for name in ("object_yaw", "grasp_yaw"):
            check_real(name, getattr(self, name))
        check_real("mu", self.mu, 0.0)


@dataclass(frozen=True)
class TrialOutcome:
    """The result of one trial.

    Attributes
    ----------
    success : bool
    reason : str
        One of :data:`REASONS`.
    opening : float
        Start opening between the pads' inner faces (m).
    sim_time : float
        Simulated seconds.
    lifted : float
        Rise of the object's centre of mass at the end (m).
    """

    success: bool
    reason: str
    opening: float
    sim_time: float
    lifted: float

    def __post_init__(self) -> None:
        if self.reason not in REASONS or self.success != (self.reason == "held"):
            raise ConfigError(
                f"a trial's reason must be one of {', '.join(REASONS)} and "
                f"'held' exactly when it succeeded, got {self.reason!r}"
            )


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def start_opening(scene: Scene, pose: TrialPose) -> float | None:
    """Half-opening (pad centre to gripper centre, m) that clears the object, or
    None when the object is wider along the axis than the gripper opens.

    Parameters
    ----------
    scene : Scene
    pose : TrialPose
    """
    cfg = scene.cfg
    pt = cfg.pad_thickness / 2
    q_max = cfg.max_opening / 2 + pt
    world = scene.obj.footprint @ _rot(pose.object_yaw).T + np.asarray(pose.object_xy)
    local = (world - np.asarray(pose.grasp_xy)) @ _rot(pose.grasp_yaw)
    band = np.abs(local[:, 1]) <= cfg.pad_width / 2 + _CLEARANCE
    if not band.any():
        return q_max
    need = float(np.abs(local[band, 0]).max()) + pt + _CLEARANCE
    return need if need <= q_max else None


class _Runner:
    """Steps one trial, watching for instability and recording frames."""

    def __init__(self, scene: Scene, record_every: int | None) -> None:
        self.mj = require_mujoco()
        self.s = scene
        self.t = 0.0
        self.record_every = record_every
        self.frames: list[tuple[str, float, np.ndarray, np.ndarray]] = []
        self.steps = 0
        self.phase = "settle"

    def step(self, hand: np.ndarray | None = None) -> None:
        d = self.s.data
        if hand is not None:
            d.mocap_pos[0] = hand
        self.mj.mj_step(self.s.model, d)
        self.t += self.s.model.opt.timestep
        self.steps += 1
        if self.record_every and self.steps % self.record_every == 0:
            self.frames.append((self.phase, self.t, d.qpos.copy(), d.mocap_pos[0].copy()))

    def unstable(self) -> bool:
        d = self.s.data
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return True
        if d.warning[self.mj.mjtWarning.mjWARN_BADQACC].number > 0:
            return True
        a = self.s.object_qpos
        if float(np.linalg.norm(d.qvel[0:3])) > _MAX_SPEED or abs(d.qpos[a + 2]) > 1.0:
            return True
        n = d.ncon
        return bool(n and float(d.contact.dist[:n].min()) < -_MAX_PENETRATION)

    def pads_touching(self) -> bool:
        d = self.s.data
        n = d.ncon
        if not n:
            return False
        g = d.contact.geom[:n]
        obj = np.isin(g, self.s.object_geoms)
        found = []
        for pad in self.s.pads:
            found.append(
                bool(np.any(((g[:, 0] == pad) & obj[:, 1]) | ((g[:, 1] == pad) & obj[:, 0])))
            )
        return all(found)

    def any_pad_touching(self) -> bool:
        d = self.s.data
        n = d.ncon
        if not n:
            return False
        g = d.contact.geom[:n]
        pad = np.isin(g, self.s.pads)
        obj = np.isin(g, self.s.object_geoms)
        return bool(np.any((pad[:, 0] & obj[:, 1]) | (pad[:, 1] & obj[:, 0])))


def run_trial(
    scene: Scene, pose: TrialPose, *, record_every: int | None = None
) -> tuple[TrialOutcome, list]:
    """Run one trial in ``scene`` (reset first, so trials do not depend on order).

    Parameters
    ----------
    scene : Scene
    pose : TrialPose
    record_every : int, optional
        Keep ``(phase, t, qpos, hand position)`` every this many steps (for pictures).

    Returns
    -------
    TrialOutcome, list
        The outcome and the recorded frames (empty unless ``record_every``).
    """
    mj = require_mujoco()
    m, d, cfg = scene.model, scene.data, scene.cfg
    half = start_opening(scene, pose)
    if half is None:
        return TrialOutcome(False, "too_wide", math.nan, 0.0, 0.0), []
    mj.mj_resetData(m, d)
    a = scene.object_qpos
    d.qpos[a : a + 3] = (pose.object_xy[0], pose.object_xy[1], 0.0005)
    d.qpos[a + 3 : a + 7] = (math.cos(pose.object_yaw / 2), 0.0, 0.0, math.sin(pose.object_yaw / 2))
    for j in scene.pad_joints:
        d.qpos[m.jnt_qposadr[j]] = half
    hand = np.array([pose.grasp_xy[0], pose.grasp_xy[1], scene.obj.height / 2])
    quat = (math.cos(pose.grasp_yaw / 2), 0.0, 0.0, math.sin(pose.grasp_yaw / 2))
    d.mocap_pos[0] = hand
    d.mocap_quat[0] = quat
    b = scene.hand_qpos
    d.qpos[b : b + 3] = hand
    d.qpos[b + 3 : b + 7] = quat
    m.geom_friction[list(scene.pads), 0] = max(float(pose.mu), 0.0)
    d.ctrl[0] = half
    mj.mj_forward(m, d)
    run = _Runner(scene, record_every)
    opening = 2.0 * (half - cfg.pad_thickness / 2)

    def outcome(ok: bool, reason: str) -> tuple[TrialOutcome, list]:
        z0 = 0.5 * scene.obj.height
        lifted = (
            float(d.xipos[scene.object_body][2] - z0) if np.all(np.isfinite(d.xipos)) else math.nan
        )
        return TrialOutcome(ok, reason, opening, run.t, lifted), run.frames

    dt = m.opt.timestep
    for _ in range(int(round(0.05 / dt))):
        run.step()
    if run.unstable():
        return outcome(False, "unstable")
    z_rest = float(d.xipos[scene.object_body][2])
    run.phase = "close"
    d.ctrl[0] = -(cfg.max_opening / 2 + cfg.pad_thickness)
    touched = False
    for i in range(int(round(((half - cfg.pad_thickness / 2) / cfg.close_speed + 0.2) / dt))):
        run.step()
        # Observing only: the checks read contacts and change no state.
        if not touched and i % _CHECK_EVERY == 0:
            touched = run.any_pad_touching()
    if run.unstable():
        return outcome(False, "unstable")
    if not run.pads_touching():
        # A pad met the object and the grasp still ended without both: the pinch
        # pushed it out in the plane (the planar model's failure of force closure).
        return outcome(False, "squeezed_out" if touched or run.any_pad_touching() else "missed")
    return lift_and_shake(run, scene, hand, z_rest, outcome)


def _never() -> bool:
    return False


def lift_and_shake(run, scene, hand: np.ndarray, z_rest: float, outcome, fell=_never):
    """The last phases of a trial, after the pads closed: lift, shake, hold.

    The hand rises ``lift_height`` along a half cosine over ``lift_time``,
    then shakes by ``shake_amplitude`` along x, y and z in turn (one period of
    ``1 / shake_freq`` each) and holds still for 0.1 s. The object is held if
    both pads still touch it and it rose at least half the lift.

    Parameters
    ----------
    run : _Runner
        The trial's stepper (phases, recorded frames, contact checks).
    scene : Scene or MeshScene
        Its ``model``, ``data``, ``cfg`` and ``object_body`` are read.
    hand : (3,) float
        The hand's position at the end of the close (m).
    z_rest : float
        The object's centre height before the lift (m).
    outcome : callable
        ``outcome(ok, reason)``, the trial's result with its frames.
    fell : callable, optional
        True when the object has fallen away (a trial with no table); checked
        after each phase before the stability check.

    Returns
    -------
    TrialOutcome, list
    """
    d, cfg = scene.data, scene.cfg
    dt = scene.model.opt.timestep
    run.phase = "lift"
    n = int(round(cfg.lift_time / dt))
    for i in range(1, n + 1):
        h = hand.copy()
        h[2] += cfg.lift_height * 0.5 * (1.0 - math.cos(math.pi * i / n))
        run.step(h)
    if fell():
        return outcome(False, "dropped")
    if run.unstable():
        return outcome(False, "unstable")
    top = hand.copy()
    top[2] += cfg.lift_height

    def held() -> bool:
        rise = float(d.xipos[scene.object_body][2]) - z_rest
        return run.pads_touching() and rise >= 0.5 * cfg.lift_height

    if not held():
        return outcome(False, "dropped")
    run.phase = "shake"
    n = int(round(1.0 / (cfg.shake_freq * dt)))
    amp = cfg.shake_amplitude
    for axis in range(3):
        for i in range(1, n + 1):
            h = top.copy()
            h[axis] += amp * 0.5 * (1.0 - math.cos(2.0 * math.pi * i / n))
            run.step(h)
        if fell():
            return outcome(False, "shaken_out")
        if run.unstable():
            return outcome(False, "unstable")
    run.phase = "hold"
    for _ in range(int(round(0.1 / dt))):
        run.step(top)
    if fell():
        return outcome(False, "shaken_out")
    if run.unstable():
        return outcome(False, "unstable")
    return outcome(True, "held") if held() else outcome(False, "shaken_out")
