"""The MuJoCo scene of a trial: table, object, parallel-jaw gripper.

The object is given as convex pieces (:class:`ObjectGeometry`); two builders
make it: :func:`prism_geometry` (a planar silhouette's convex pieces extruded,
what the 2D planner's objects are) and :func:`mesh_geometry` (a triangle mesh,
for the 3D objects to come; a non-convex mesh should arrive already cut into
pieces, since MuJoCo collides each mesh geom as its convex hull).

The gripper is a dynamic body welded to a mocap target (the trial moves the
target every step; a weld, not the mocap body itself, carries the pads, because
contacts with a teleported mocap body see no velocity and its friction cannot
hold anything) carrying two pads on slide joints along its local ``x``, held equal by a
joint equality (one prismatic degree of freedom, as a parallel-jaw gripper's
linkage couples its fingers) and driven by one position servo whose force is
clipped at ``grip_force``. Pads touch the object only: their collision bits
exclude each other, and their ``priority`` makes the pad-object friction the
pads' coefficient alone (MuJoCo otherwise takes the larger of the two geoms').
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import ShapeError
from mabgrasp.physics.config import TrialConfig
from mabgrasp.physics.engine import require_mujoco


@dataclass(frozen=True)
class ObjectGeometry:
    """A rigid object as convex pieces in its own frame (metres).

    Attributes
    ----------
    pieces : tuple of (n_i, 3) float64
        Vertices of each convex piece; the object frame's ``z = 0`` is the face
        that rests on the table.
    footprint : (m, 2) float64
        The outline seen from above (for the opening check and for plots).
    height : float
        Extent along ``z`` (m).
    """

    pieces: tuple = field(repr=False)
    footprint: np.ndarray = field(repr=False)
    height: float

    def __post_init__(self) -> None:
        if not self.pieces:
            raise ShapeError("an object needs at least one convex piece")
        for p in self.pieces:
            a = np.asarray(p)
            if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] < 4 or not np.all(np.isfinite(a)):
                raise ShapeError("every piece must be a finite (n >= 4, 3) vertex array")


def prism_geometry(
    pieces_2d, thickness: float, origin=(0.0, 0.0), scale: float = 1.0
) -> ObjectGeometry:
    """Convex planar pieces extruded into a prism.

    Parameters
    ----------
    pieces_2d : sequence of (n_i, 2) float
        Convex pieces (:func:`mabgrasp.physics.geometry.convex_pieces`), in any
        unit; multiplied by ``scale`` to metres after ``origin`` is subtracted.
    thickness : float
        Prism height (m).
    origin : (2,) float
        The point of the plane that becomes the object frame's origin (the
        centre the pose perturbation rotates about).
    scale : float
        Metres per unit of ``pieces_2d``.

    Returns
    -------
    ObjectGeometry
    """
    o = np.asarray(origin, dtype=np.float64)
    out = []
    for p in pieces_2d:
        q = (np.asarray(p, dtype=np.float64) - o) * scale
        lo = np.column_stack([q, np.zeros(len(q))])
        hi = np.column_stack([q, np.full(len(q), float(thickness))])
        out.append(np.vstack([lo, hi]))
    foot = np.vstack([_densify((np.asarray(p, dtype=np.float64) - o) * scale) for p in pieces_2d])
    return ObjectGeometry(pieces=tuple(out), footprint=foot, height=float(thickness))


def mesh_geometry(vertices, faces=None) -> ObjectGeometry:
    """A triangle mesh (metres, ``z = 0`` on the table) as one convex piece.

    The slot for 3D objects: MuJoCo collides a mesh as its convex hull, which is
    exact for convex meshes; a non-convex one should be decomposed first (e.g.
    by CoACD) and passed as pieces to :class:`ObjectGeometry` directly.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (f, 3) int, optional
        Unused by the collider (the hull needs vertices only); accepted so that a
        mesh loader can pass what it has.
    """
    v = np.asarray(vertices, dtype=np.float64)
    v = v - np.array([0.0, 0.0, v[:, 2].min()])
    return ObjectGeometry(pieces=(v,), footprint=v[:, :2].copy(), height=float(v[:, 2].max()))


def _densify(poly: np.ndarray, step: float = 0.001) -> np.ndarray:
    """Points along a closed polygon's edges at most ``step`` (m) apart: the
    opening check tests points, and a long edge may cross the pads' band between
    its vertices."""
    out = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        k = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / step)))
        out.append(a + (b - a) * (np.arange(k)[:, None] / k))
    return np.vstack(out)


def mjcf_floats(a) -> str:
    """``a``'s values as an MJCF attribute (space-separated, 6 significant digits)."""
    return " ".join(f"{x:.6g}" for x in np.ravel(a))


def object_xml(obj: ObjectGeometry, density: float) -> tuple[str, str]:
    """The object's MJCF: one mesh asset per convex piece, and one geom per
    piece of ``density`` (kg/m^3) colliding with the table and the hand."""
    assets = "\n".join(
        f'<mesh name="piece{i}" vertex="{mjcf_floats(p)}"/>' for i, p in enumerate(obj.pieces)
    )
    geoms = "\n".join(
        f'<geom type="mesh" mesh="piece{i}" density="{density:.6g}" '
        f'contype="1" conaffinity="1" condim="3" rgba="0.8 0.5 0.2 1"/>'
        for i in range(len(obj.pieces))
    )
    return assets, geoms


def coupling_xml(kp: float, q_max: float, grip_force: float) -> str:
    """The end of a trial's MJCF, shared by planar and mesh scenes: the pads'
    joint equality (one prismatic degree of freedom), the hand's weld to the
    mocap target, and the position servo on ``pad_r`` (gain ``kp``, targets
    within ``+-q_max`` m, force clipped at ``grip_force`` N)."""
    return f"""  <equality>
    <joint joint1="pad_l" joint2="pad_r"/>
    <weld body1="hand" body2="target"/>
  </equality>
  <actuator>
    <position name="grip" joint="pad_r" kp="{kp:.6g}" ctrlrange="{-q_max:.6g} {q_max:.6g}"
              forcerange="{-grip_force:.6g} {grip_force:.6g}"/>
  </actuator>
</mujoco>"""


def scene_handles(model) -> dict:
    """The ids a trial reads off a compiled scene, by the names both scene
    builders give: the object's body, geoms and free joint's qpos address, the
    pads and their joints, the hand's qpos address (:class:`Scene`'s fields)."""
    mujoco = require_mujoco()

    def joint(n: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)

    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    return {
        "object_body": body,
        "object_geoms": np.flatnonzero(model.geom_bodyid == body),
        "pads": tuple(
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("pad_l", "pad_r")
        ),
        "pad_joints": (joint("pad_l"), joint("pad_r")),
        "object_qpos": int(model.jnt_qposadr[joint("object")]),
        "hand_qpos": int(model.jnt_qposadr[joint("hand")]),
    }


def scene_xml(obj: ObjectGeometry, cfg: TrialConfig) -> str:
    """The MJCF text of the scene (see the module docstring)."""
    h = obj.height
    pt, pw, ph = cfg.pad_thickness / 2, cfg.pad_width / 2, cfg.pad_height / 2
    q_max = cfg.max_opening / 2 + pt
    # Damping on each of the two coupled joints sets the free closing speed:
    # v = F / (2 d) once the servo saturates at F.
    damping = cfg.grip_force / (2.0 * cfg.close_speed)
    # Stiff enough to saturate at grip_force 5 mm before its target.
    kp = cfg.grip_force / 0.005
    assets, geoms = object_xml(obj, cfg.density)
    pad = (
        f'type="box" size="{pt:.6g} {pw:.6g} {ph:.6g}" contype="2" conaffinity="1" '
        f'condim="3" priority="1" friction="0.5 0.005 0.0001" mass="0.05" '
        f'rgba="0.3 0.3 0.8 1"'
    )
    return f"""<mujoco model="mabgrasp_trial">
  <option timestep="{cfg.timestep:.6g}" integrator="implicitfast" cone="elliptic"
          impratio="{cfg.impratio:.6g}"/>
  <visual><global offwidth="640" offheight="480"/></visual>
  <default>
    <geom solref="{2 * cfg.timestep:.6g} 1" solimp="0.95 0.99 0.001"/>
    <equality solref="{2 * cfg.timestep:.6g} 1" solimp="0.95 0.99 0.001"/>
  </default>
  <asset>{assets}</asset>
  <worldbody>
    <light pos="0 0 1.0" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="0.5 0.5 0.01" contype="1" conaffinity="1"
          priority="1" friction="{cfg.table_friction:.6g} 0.005 0.0001" rgba="0.9 0.9 0.9 1"/>
    <body name="object" pos="0 0 0">
      <freejoint name="object"/>
      {geoms}
    </body>
    <body name="target" mocap="true" pos="0 0 {h / 2:.6g}"/>
    <body name="hand" pos="0 0 {h / 2:.6g}" gravcomp="1">
      <freejoint name="hand"/>
      <geom type="box" size="{pt:.6g} {pw:.6g} 0.005" pos="0 0 {ph + 0.01:.6g}" mass="0.5"
            contype="0" conaffinity="0" rgba="0.2 0.2 0.2 0.4"/>
      <body name="pad_r" gravcomp="1">
        <joint name="pad_r" type="slide" axis="1 0 0" range="{pt:.6g} {q_max:.6g}"
               damping="{damping:.6g}" limited="true"/>
        <geom name="pad_r" {pad}/>
      </body>
      <body name="pad_l" gravcomp="1">
        <joint name="pad_l" type="slide" axis="-1 0 0" range="{pt:.6g} {q_max:.6g}"
               damping="{damping:.6g}" limited="true"/>
        <geom name="pad_l" {pad}/>
      </body>
    </body>
  </worldbody>
{coupling_xml(kp, q_max, cfg.grip_force)}"""


@dataclass
class Scene:
    """A compiled scene and the ids a trial needs (one per object and config).

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    obj : ObjectGeometry
    cfg : TrialConfig
    """

    model: object
    data: object
    obj: ObjectGeometry
    cfg: TrialConfig
    object_body: int = 0
    object_geoms: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pads: tuple = (0, 0)
    pad_joints: tuple = (0, 0)
    object_qpos: int = 0
    hand_qpos: int = 0


def build_scene(obj: ObjectGeometry, cfg: TrialConfig | None = None) -> Scene:
    """Compile the scene of ``obj`` (once; trials reset and reuse it).

    Raises
    ------
    MissingExtraError
        MuJoCo is not installed.
    """
    mujoco = require_mujoco()
    cfg = cfg or TrialConfig()
    model = mujoco.MjModel.from_xml_string(scene_xml(obj, cfg))
    data = mujoco.MjData(model)
    return Scene(model=model, data=data, obj=obj, cfg=cfg, **scene_handles(model))
