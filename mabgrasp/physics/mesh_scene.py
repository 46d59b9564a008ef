"""The MuJoCo scene of a mesh trial: a free object and the plan's gripper.

The object is the mesh's convex pieces (:mod:`mabgrasp.physics.decompose`) in
one free body whose frame is the mesh's own (metres), of density
``density``. There is no table: the 3D model samples approaches over the
whole sphere and has no table either, so a table would fail grasps from below
for a reason the model never scored (reachability, not the grasp); instead the
object floats, gravity off, until the pads have closed (as if a fixture
released it once grasped), and gravity comes on for the lift and the shake.

The gripper is the plan's preset (:class:`mabgrasp.mesh.grippers.Gripper`) in
its own frame: ``x`` the closing axis, ``y`` the approach (the hand moves along
``+y`` to reach the object; the grasp centre is the pads' centre), ``z = x x y``.
Each pad is a box ``pad_depth`` thick along ``x``, ``pad_height`` along ``y``,
``pad_width`` along ``z``; a finger of the same section runs from the pad's
back edge to the palm face at ``y = -finger_length``; the palm is a block
``PALM_DEPTH`` deep behind it, as wide as the open hand. Pads, fingers and
palm all collide with the object (a grasp whose open hand is already in the
object fails as ``"blocked"``). As in the planar scene
(:mod:`mabgrasp.physics.scene`), the hand is a dynamic body welded to a mocap
target, the two pads are coupled by a joint equality and driven by one
position servo whose force is clipped at ``grip_force``, and the pads'
``priority`` makes the hand-object friction the hand's coefficient alone (the
trial's draw, on pads, fingers and palm alike).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from mabgrasp.errors import check_real
from mabgrasp.physics.config import TrialConfig
from mabgrasp.physics.decompose import Decomposition
from mabgrasp.physics.engine import require_mujoco
from mabgrasp.physics.scene import (
    ObjectGeometry,
    Scene,
    coupling_xml,
    object_xml,
    scene_handles,
)

__all__ = ["PALM_DEPTH", "MeshScene", "MeshSettings", "build_mesh_scene", "mesh_scene_xml"]

#: Depth (m) of the palm block behind the palm face.
PALM_DEPTH = 0.04


@dataclass(frozen=True)
class MeshSettings:
    """What a mesh trial adds to :class:`~mabgrasp.physics.config.TrialConfig`.

    Parameters
    ----------
    density : float
        Object density (kg/m^3) over the pieces' volume: 500, between a
        hollow scanned container and a solid plastic part (a 7 x 7 x 21 cm
        chips tube weighs ~0.4 kg).
    grip_force : float
        The servo's force limit (N), which the two coupled pads share: each
        squeezes with ``grip_force / 2`` once both touch. 40 N: within the
        presets' ranges (Franka Hand 70 N continuous, Robotiq 2F-85 20-235 N)
        and enough, at the mean friction 0.5, to hold 1.3 kg through the
        5 m/s^2 shake (2 x 0.5 x 20 N >= m (9.81 + 5) m/s^2).
    decomposition : Decomposition
        CoACD's parameters.
    """

    density: float = 500.0
    grip_force: float = 40.0
    decomposition: Decomposition = field(default_factory=Decomposition)

    def __post_init__(self) -> None:
        for name in ("density", "grip_force"):
            object.__setattr__(
                self, name, check_real(name, getattr(self, name), 0.0, low_open=True)
            )

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class MeshScene(Scene):
    """A compiled mesh scene: :class:`~mabgrasp.physics.scene.Scene` plus the
    gripper, the settings and the geoms of the fingers and palm."""

    gripper: object = None
    settings: MeshSettings = field(default_factory=MeshSettings)
    hand_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def mesh_scene_xml(obj: ObjectGeometry, gripper, cfg: TrialConfig, settings: MeshSettings) -> str:
    """The MJCF text of a mesh trial's scene (see the module docstring)."""
    g = gripper
    pd, ph, pw = g.pad_depth / 2, g.pad_height / 2, g.pad_width / 2
    q_open = g.max_width / 2 + pd
    f_len = g.finger_length - ph
    damping = settings.grip_force / (2.0 * cfg.close_speed)
    kp = settings.grip_force / 0.005
    assets, geoms = object_xml(obj, settings.density)
    hand = 'contype="2" conaffinity="1" condim="3" priority="1" rgba="0.2 0.2 0.2 0.5"'
    finger = (
        f'<geom name="finger_{{s}}" type="box" size="{pd:.6g} {f_len / 2:.6g} {pw:.6g}" '
        f'pos="0 {-(ph + f_len / 2):.6g} 0" mass="0.02" {hand}/>'
        if f_len > 1e-6
        else ""
    )
    pad = (
        f'type="box" size="{pd:.6g} {ph:.6g} {pw:.6g}" contype="2" conaffinity="1" '
        f'condim="3" priority="1" friction="0.5 0.005 0.0001" mass="0.05" '
        f'rgba="0.3 0.3 0.8 1"'
    )
    palm = (
        f'<geom name="palm" type="box" size="{q_open + pd:.6g} {PALM_DEPTH / 2:.6g} {pw:.6g}" '
        f'pos="0 {-(g.finger_length + PALM_DEPTH / 2):.6g} 0" mass="0.5" {hand}/>'
    )
    ts = 2 * cfg.timestep
    return f"""<mujoco model="mabgrasp_mesh_trial">
  <option timestep="{cfg.timestep:.6g}" integrator="implicitfast" cone="elliptic"
          impratio="{cfg.impratio:.6g}" gravity="0 0 0"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <geom solref="{ts:.6g} 1" solimp="0.95 0.99 0.001"/>
    <equality solref="{ts:.6g} 1" solimp="0.95 0.99 0.001"/>
  </default>
  <asset>{assets}</asset>
  <worldbody>
    <light pos="0 0 1.0" dir="0 0 -1" directional="true"/>
    <body name="object" pos="0 0 0">
      <freejoint name="object"/>
      {geoms}
    </body>
    <body name="target" mocap="true" pos="0 0 0"/>
    <body name="hand" pos="0 0 0" gravcomp="1">
      <freejoint name="hand"/>
      {palm}
      <body name="pad_r" gravcomp="1">
        <joint name="pad_r" type="slide" axis="1 0 0" range="{pd:.6g} {q_open:.6g}"
               damping="{damping:.6g}" limited="true"/>
        <geom name="pad_r" {pad}/>
        {finger.format(s="r")}
      </body>
      <body name="pad_l" gravcomp="1">
        <joint name="pad_l" type="slide" axis="-1 0 0" range="{pd:.6g} {q_open:.6g}"
               damping="{damping:.6g}" limited="true"/>
        <geom name="pad_l" {pad}/>
        {finger.format(s="l")}
      </body>
    </body>
  </worldbody>
{coupling_xml(kp, q_open, settings.grip_force)}"""


def build_mesh_scene(
    pieces, gripper, cfg: TrialConfig | None = None, settings: MeshSettings | None = None
) -> MeshScene:
    """Compile the scene of a mesh object (once; trials reset and reuse it).

    Parameters
    ----------
    pieces : sequence of (n_i, 3) float
        Convex pieces in the mesh's frame (m).
    gripper : mabgrasp.mesh.grippers.Gripper
        Or anything with its attributes.
    cfg : TrialConfig, optional
        Timing, lift, shake, friction ratio (its planar fields are unused).
    settings : MeshSettings, optional

    Raises
    ------
    MissingExtraError
        MuJoCo is not installed.
    """
    mujoco = require_mujoco()
    cfg = cfg or TrialConfig()
    settings = settings or MeshSettings()
    ps = tuple(np.asarray(p, np.float64) for p in pieces)
    allv = np.vstack(ps)
    obj = ObjectGeometry(pieces=ps, footprint=allv[:, :2].copy(), height=float(np.ptp(allv[:, 2])))
    model = mujoco.MjModel.from_xml_string(mesh_scene_xml(obj, gripper, cfg, settings))
    data = mujoco.MjData(model)

    def gid(n: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)

    hand = [gid(n) for n in ("palm", "finger_l", "finger_r")]
    return MeshScene(
        model=model,
        data=data,
        obj=obj,
        cfg=cfg,
        **scene_handles(model),
        gripper=gripper,
        settings=settings,
        hand_geoms=np.array([h for h in hand if h >= 0], np.int64),
    )
