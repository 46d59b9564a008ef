"""A strip of frames of one trial: MuJoCo's offscreen renderer, or matplotlib.

:func:`trial_strip` replays a trial's recorded states and renders a few of them
with MuJoCo's own renderer (``mujoco.Renderer``; without a display it needs an
offscreen OpenGL backend, EGL here, see :func:`mabgrasp.physics.engine.require_mujoco`).
Where no backend works it draws the same frames with matplotlib instead: the
object's outline and the pads seen from the side and from above. It returns
which of the two it used.
"""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.physics.engine import require_mujoco
from mabgrasp.physics.mesh_scene import MeshScene
from mabgrasp.physics.mesh_trial import run_mesh_trial
from mabgrasp.physics.scene import Scene
from mabgrasp.physics.trial import TrialOutcome, TrialPose, run_trial


def _pick(frames: list, n: int) -> list:
    """``n`` frames spread over the trial, the last one included."""
    if len(frames) <= n:
        return frames
    idx = np.linspace(0, len(frames) - 1, n).round().astype(int)
    return [frames[i] for i in idx]


def _render_mujoco(scene: Scene, frames: list, size: tuple[int, int]) -> list[np.ndarray]:
    mj = require_mujoco()
    m, d = scene.model, scene.data
    images = []
    with mj.Renderer(m, size[1], size[0]) as r:
        cam = mj.MjvCamera()
        for _phase, _t, qpos, hand in frames:
            d.qpos[:] = qpos
            d.mocap_pos[0] = hand
            mj.mj_forward(m, d)
            if isinstance(scene, MeshScene):  # no table; objects up to ~25 cm
                cam.lookat[:] = hand
                cam.distance, cam.azimuth, cam.elevation = 0.4, 60.0, -20.0
            else:
                cam.lookat[:] = (hand[0], hand[1], max(hand[2] - 0.02, 0.02))
                cam.distance, cam.azimuth, cam.elevation = 0.22, 60.0, -20.0
            r.update_scene(d, camera=cam)
            images.append(r.render().copy())
    return images


def trial_strip(
    scene: Scene,
    pose: TrialPose,
    path: str,
    *,
    n_frames: int = 6,
    size: tuple[int, int] = (320, 240),
    title: str = "",
) -> tuple[str, TrialOutcome]:
    """Run one trial and save a strip of ``n_frames`` of it as a PNG.

    Parameters
    ----------
    scene : Scene or MeshScene
    pose : TrialPose or MeshTrialPose
        (A mesh scene's trial is :func:`~mabgrasp.physics.mesh_trial.run_mesh_trial`.)
    path : str
        The PNG to write.
    n_frames : int
    size : (width, height)
        Pixels of each MuJoCo frame.
    title : str

    Returns
    -------
    str, TrialOutcome
        ``"mujoco"`` (offscreen renderer) or ``"matplotlib"`` (the fallback
        drawing), and the trial's outcome.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = max(1, int(round(0.05 / scene.cfg.timestep)))
    run = run_mesh_trial if isinstance(scene, MeshScene) else run_trial
    outcome, frames = run(scene, pose, record_every=steps)
    frames = _pick(frames, n_frames)
    try:
        images = _render_mujoco(scene, frames, size)
        kind = "mujoco"
    except Exception:  # any GL failure: no backend here, draw instead
        images, kind = None, "matplotlib"
    fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 2.4), squeeze=False)
    for i, (ax, (phase, t, qpos, hand)) in enumerate(zip(axes[0], frames, strict=True)):
        if images is not None:
            ax.imshow(images[i])
            ax.set_axis_off()
        elif isinstance(scene, MeshScene):
            _draw_mesh(ax, scene, qpos, hand)
        else:
            _draw(ax, scene, qpos, hand, pose)
        ax.set_title(f"{phase} t={t:.2f} s", fontsize=8)
    fig.suptitle(f"{title} {outcome.reason} ({kind})".strip(), fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return kind, outcome


def _draw(ax, scene: Scene, qpos: np.ndarray, hand: np.ndarray, pose: TrialPose) -> None:
    """Side view along the pads' normal plane: object footprint height band and pads."""
    a = scene.object_qpos
    x, y, z = qpos[a : a + 3]
    w, _, _, qz = qpos[a + 3 : a + 7]
    yaw = 2.0 * math.atan2(qz, w)
    c, s = math.cos(yaw), math.sin(yaw)
    foot = scene.obj.footprint @ np.array([[c, s], [-s, c]]) + (x, y)
    g, sg = math.cos(pose.grasp_yaw), math.sin(pose.grasp_yaw)
    along = (foot - hand[:2]) @ np.array([g, sg])
    ax.fill_between(
        [along.min(), along.max()], z, z + scene.obj.height, color="tab:orange", alpha=0.6
    )
    q = qpos[scene.model.jnt_qposadr[scene.pad_joints[1]]]
    ph = scene.cfg.pad_height / 2
    for side in (-1, 1):
        ax.add_patch(_rect(side * q, hand[2], scene.cfg.pad_thickness, 2 * ph))
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlim(-0.08, 0.08)
    ax.set_ylim(-0.01, 0.16)
    ax.set_aspect("equal")


def _rect(cx: float, cz: float, w: float, h: float):
    from matplotlib.patches import Rectangle

    return Rectangle((cx - w / 2, cz - h / 2), w, h, color="tab:blue")


def _draw_mesh(ax, scene: MeshScene, qpos: np.ndarray, hand: np.ndarray) -> None:
    """Side view (world x, z) of a mesh trial: the pieces' vertices and the pad centres."""
    a = scene.object_qpos
    w, x, y, z = qpos[a + 3 : a + 7]
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    pts = np.vstack(scene.obj.pieces) @ r.T + qpos[a : a + 3]
    ax.scatter(pts[:, 0], pts[:, 2], s=1, color="tab:orange", alpha=0.4)
    b = scene.hand_qpos
    w, x, y, z = qpos[b + 3 : b + 7]
    axis = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)])
    q = qpos[scene.model.jnt_qposadr[scene.pad_joints[1]]]
    for side in (-1, 1):
        c = hand + side * q * axis
        ax.plot(c[0], c[2], "s", color="tab:blue", ms=6)
    ax.set_xlim(hand[0] - 0.15, hand[0] + 0.15)
    ax.set_ylim(hand[2] - 0.15, hand[2] + 0.15)
    ax.set_aspect("equal")
