"""N physical trials of a planned grasp: the library call behind ``mabgrasp simulate``.

A trial is a physical version of a pull: trial ``i`` of arm ``k`` takes the
grasp-axis angle and centre, the object's rotation and translation and the
friction coefficient of pull index ``TRIAL_START + i`` of arm ``k`` from the
plan's own reward kernel (:func:`mabgrasp.planar.quality.reward.perturbations`, the
counter streams of :mod:`mabgrasp.rng` under the plan's uncertainty model and
``seed``), so trials are deterministic from the seed, never reuse a pull the
plan saw, and (common random numbers) trial ``i`` of every arm shares its
object pose. What differs from a pull is the shape: the trial's object is the
*true* silhouette (``problem.shape``), of which the GPIS the planner sampled is
only a belief, extruded into a prism (:mod:`.config`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from mabgrasp.errors import ConfigError, SimulationError, check_int
from mabgrasp.physics.config import TrialConfig
from mabgrasp.physics.engine import engine_version
from mabgrasp.physics.geometry import convex_pieces, outline
from mabgrasp.physics.mesh_adapter import is_mesh, mesh_scene_of, mesh_trial_poses
from mabgrasp.physics.mesh_scene import MeshSettings
from mabgrasp.physics.scene import ObjectGeometry, Scene, build_scene, prism_geometry
from mabgrasp.physics.trial import REASONS, TrialOutcome, TrialPose, run_trial

#: First pull index of physical trials (far from the plan's pulls and from
#: :data:`mabgrasp.planning.verify.VERIFY_START`, so they are fresh draws).
TRIAL_START = 1 << 43


@dataclass(frozen=True)
class Simulation:
    """What N trials of one grasp gave (the JSON's ``simulated`` object).

    Attributes
    ----------
    arm : int
    trials, successes : int
    rate : float
        ``successes / trials``.
    ci_low, ci_high : float
        Clopper-Pearson interval at ``level``.
    level : float
    reasons : dict
        Trials per outcome reason (:data:`mabgrasp.physics.trial.REASONS`).
    engine : str
        ``"mujoco X.Y.Z"``.
    seed, start : int
        The draws' seed and first pull index.
    params : dict
        The :class:`TrialConfig`.
    wall_s : float
        Seconds of the trials (scene built included).
    """

    arm: int
    trials: int
    successes: int
    rate: float
    ci_low: float
    ci_high: float
    level: float
    reasons: dict
    engine: str
    seed: int
    start: int
    params: dict = field(repr=False)
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def object_geometry(problem, cfg: TrialConfig) -> ObjectGeometry:
    """The true shape of ``problem`` as an extruded prism in metres.

    The object frame's origin is the centre the plan's pose perturbation
    rotates about (the estimated centre of mass, or the grid centre).
    """
    from mabgrasp.planar.problem import GraspProblem
    from mabgrasp.planar.quality.reward import _pose_center

    if not isinstance(problem, GraspProblem):
        raise SimulationError(
            f"the physics check simulates planar objects (extruded "
            f"silhouettes) for now, not a {type(problem).__name__}"
        )
    poly = outline(problem.shape.sdf, cfg.outline_tolerance)
    return prism_geometry(
        convex_pieces(poly), cfg.thickness, origin=_pose_center(problem), scale=cfg.cell_size
    )


def trial_poses(
    problem, arm: int, n: int, seed: int, cfg: TrialConfig, start: int = TRIAL_START
) -> list[TrialPose]:
    """The trials' draws of ``arm``: pull indices ``start .. start + n - 1``.

    Parameters
    ----------
    problem : GraspProblem
    arm, n, seed : int
    cfg : TrialConfig
        For ``cell_size`` (cells to metres).
    start : int

    Returns
    -------
    list of TrialPose
    """
    from mabgrasp.planar.quality.reward import _pose_center, pack_reward_kernel, perturbations
    from mabgrasp.rng import seed_key

    kern = pack_reward_kernel(problem, seed_key(int(seed)), True)
    arms = np.full(n, int(arm), dtype=np.int64)
    pulls = np.arange(start, start + n, dtype=np.int64)
    p = perturbations(kern, arms, pulls)
    centre = _pose_center(problem)
    c = cfg.cell_size
    out = []
    for psi, yx, yy, tx, ty, phi, mu in p:
        out.append(
            TrialPose(
                object_xy=(float((centre[0] + tx) * c), float((centre[1] + ty) * c)),
                object_yaw=float(phi),
                grasp_xy=(float(yx * c), float(yy * c)),
                grasp_yaw=float(psi),
                mu=float(mu),
            )
        )
    return out


def run_trials(scene: Scene, poses: list) -> list[TrialOutcome]:
    """Every pose's trial in ``scene`` (a planar or a mesh scene); a trial that
    raises counts as ``"unstable"``."""
    from mabgrasp.physics.engine import require_mujoco
    from mabgrasp.physics.mesh_scene import MeshScene
    from mabgrasp.physics.mesh_trial import run_mesh_trial

    fatal = require_mujoco().FatalError
    run = run_mesh_trial if isinstance(scene, MeshScene) else run_trial
    out = []
    for pose in poses:
        try:
            o, _ = run(scene, pose)
        except (ArithmeticError, ValueError, fatal):
            # A numerical failure the engine reports by raising is a failed trial too.
            o = TrialOutcome(False, "unstable", math.nan, 0.0, math.nan)
        out.append(o)
    return out


#: The :class:`TrialConfig` fields a mesh trial uses (the rest describe planar objects).
MESH_FIELDS = (
    "close_speed",
    "lift_height",
    "lift_time",
    "shake_accel",
    "shake_freq",
    "timestep",
    "impratio",
)


def shared_params(cfg: TrialConfig) -> dict:
    """The fields of ``cfg`` a mesh trial uses."""
    d = cfg.to_dict()
    return {k: d[k] for k in MESH_FIELDS}


def summarise(
    arm: int,
    outcomes: list[TrialOutcome],
    *,
    seed: int,
    start: int,
    cfg: TrialConfig,
    wall_s: float,
    level: float = 0.95,
    extra: dict | None = None,
    planar: bool = True,
) -> Simulation:
    """The :class:`Simulation` of a list of outcomes (``extra`` joins ``params``;
    without ``planar``, the config's fields of planar objects are left out)."""
    from mabgrasp.planning.verify import clopper_pearson

    n = len(outcomes)
    s = sum(1 for o in outcomes if o.success)
    lo, hi = clopper_pearson(s, n, level)
    reasons = {r: 0 for r in REASONS}
    for o in outcomes:
        reasons[o.reason] += 1
    return Simulation(
        arm=int(arm),
        trials=n,
        successes=s,
        rate=s / n,
        ci_low=lo,
        ci_high=hi,
        level=float(level),
        reasons={k: v for k, v in reasons.items() if v},
        engine=engine_version(),
        seed=int(seed),
        start=int(start),
        params={**(cfg.to_dict() if planar else shared_params(cfg)), **(extra or {})},
        wall_s=float(wall_s),
    )


def simulate_grasp(
    problem,
    arm: int,
    n_trials: int,
    *,
    seed: int = 0,
    config: TrialConfig | None = None,
    scene: Scene | None = None,
    start: int = TRIAL_START,
    mesh: MeshSettings | None = None,
) -> Simulation:
    """Run ``n_trials`` physical trials of candidate ``arm`` of ``problem``.

    Parameters
    ----------
    problem : GraspProblem or MeshGraspModel
        The plan's problem (its uncertainty model makes the draws): a planar
        one (an extruded prism on a table) or a mesh model (the mesh's convex
        decomposition, :mod:`mabgrasp.physics.mesh_trial`).
    arm : int
        Candidate index in ``[0, K)``.
    n_trials : int
        ``>= 1``.
    seed : int
        Seed of the draws (the plan's seed reproduces the plan's model).
    config : TrialConfig, optional
    scene : Scene, optional
        A scene built for this problem and config (saves its build when
        simulating several arms of one object).
    start : int
        First pull index of the draws.
    mesh : MeshSettings, optional
        A mesh object's density, grip force and decomposition (ignored for a
        planar problem, and when ``scene`` is given).

    Returns
    -------
    Simulation

    Raises
    ------
    MissingExtraError
        MuJoCo is not installed.
    ConfigError
        A bad arm or trial count.
    """
    if scene is not None and config is not None and config != scene.cfg:
        raise ConfigError("config differs from the scene's: pass one of them")
    cfg = scene.cfg if scene is not None else (config or TrialConfig())
    n = check_int("trials", n_trials, 1)
    arm = check_int("arm", arm, 0)
    if arm >= problem.n_arms:
        raise ConfigError(f"arm must be < {problem.n_arms}, got {arm}")
    t0 = time.perf_counter()
    if is_mesh(problem):
        if scene is None:
            scene = mesh_scene_of(problem, cfg, mesh)
        poses = mesh_trial_poses(problem, arm, n, seed, start)
        outcomes = run_trials(scene, poses)
        return summarise(
            arm,
            outcomes,
            seed=seed,
            start=start,
            cfg=cfg,
            wall_s=time.perf_counter() - t0,
            planar=False,
            extra={
                "mesh": scene.settings.to_dict(),
                "gripper": problem.gripper.to_dict(),
                "collision": "coacd",
            },
        )
    if scene is None:
        scene = build_scene(object_geometry(problem, cfg), cfg)
    outcomes = run_trials(scene, trial_poses(problem, arm, n, seed, cfg, start))
    return summarise(
        arm, outcomes, seed=seed, start=start, cfg=cfg, wall_s=time.perf_counter() - t0
    )
