"""Issue 24's experiment on meshes: the 3D half of :mod:`mabgrasp.physics.experiment`.

Per mesh and noise level (:func:`mesh_object_study`), as in 2D:

* P_F of every candidate by brute force (``screen_samples`` pulls each, common
  random numbers), ``spread`` candidates picked evenly over its range, and
  their P_F re-estimated on ``refine_samples`` fresh pulls;
* the top grasp of Thompson sampling and of Dex-Net 1.0's rule after ``pulls``
  pulls, ``random_picks`` random candidates (pooled), and the nominal grasp:
  drawn among the candidates in force closure on the mean shape with no pose
  or gripper noise at the mean friction (:func:`.mesh_adapter.nominal_closure`),
  and the best Ferrari-Canny epsilon on that nominal object
  (:func:`.mesh_adapter.ferrari_canny_3d`);
* physical trials of each (:mod:`.mesh_trial`), trial ``i`` of every arm
  sharing its object pose.

The records have the planar study's layout, so :func:`.experiment.analyse`
pools them.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from mabgrasp.errors import check_real
from mabgrasp.physics.baselines import nominal_choice
from mabgrasp.physics.config import TrialConfig
from mabgrasp.physics.experiment import (
    pick_spread,
    policy_picks,
    random_arms,
    studied_arms,
    study_rows,
)
from mabgrasp.physics.mesh_scene import MeshSettings

__all__ = ["mesh_object_study", "scaled_mesh_noise"]

#: The picks of the 3D study, in report order.
MESH_PICKS = ("thompson", "dexnet", "random", "nominal", "ferrari_canny")


def scaled_mesh_noise(cfg, factor: float):
    """A mesh config with its pose, gripper and friction deviations times ``factor``
    (the shape field's, like the planar GPIS's, unchanged).

    Parameters
    ----------
    cfg : MeshConfig
    factor : float
        ``>= 0``.
    """
    factor = check_real("noise factor", factor, 0.0)
    return dataclasses.replace(
        cfg,
        sigma_t=cfg.sigma_t * factor,
        sigma_r=cfg.sigma_r * factor,
        sigma_grasp_t=cfg.sigma_grasp_t * factor,
        sigma_grasp_r=cfg.sigma_grasp_r * factor,
        mu_std=cfg.mu_std * factor,
    )


def study_model(spec: str, noise: float, n_grasps: int, seed: int):
    """The mesh model of the study at a noise factor."""
    from mabgrasp.mesh.config import MeshConfig
    from mabgrasp.models.registry import build_model

    return build_model(spec, scaled_mesh_noise(MeshConfig(n_grasps=n_grasps, seed=seed), noise))


def trial_row(model, scene, arm: int, n: int, seed: int, p_f: float, **extra) -> dict:
    """``n`` trials of ``arm`` as a study row (``extra`` joins it)."""
    from mabgrasp.physics.mesh_adapter import mesh_trial_poses
    from mabgrasp.physics.simulate import TRIAL_START, run_trials

    outs = run_trials(scene, mesh_trial_poses(model, arm, n, seed, TRIAL_START))
    reasons: dict[str, int] = {}
    for o in outs:
        reasons[o.reason] = reasons.get(o.reason, 0) + 1
    return {
        "arm": int(arm),
        "p_f": float(p_f),
        **extra,
        "trials": n,
        "successes": int(sum(o.success for o in outs)),
        "outcomes": [int(o.success) for o in outs],
        "reasons": reasons,
    }


def ferrari_canny_pick(
    spec: str,
    noise: float,
    *,
    n_grasps: int = 1000,
    trials: int = 20,
    refine_samples: int = 1000,
    seed: int = 0,
    config=None,
    settings=None,
) -> dict:
    """The study's Ferrari-Canny row alone (its trials are those a full
    :func:`mesh_object_study` gives: they depend on the arm, seed and noise only)."""
    from mabgrasp.physics.mesh_adapter import ferrari_canny_3d, mesh_scene_of, nominal_closure

    model = study_model(spec, noise, n_grasps, seed)
    eps = ferrari_canny_3d(model)
    arm = int(np.argmax(eps))
    p = _p_f(model.sampler(seed), np.array([arm]), refine_samples, 1 << 30)[0]
    scene = mesh_scene_of(model, config or TrialConfig(), settings)
    return trial_row(
        model,
        scene,
        arm,
        trials,
        seed,
        p,
        epsilon=float(eps[arm]),
        nominal_closure=float(nominal_closure(model)[arm]),
    )


def _p_f(sampler, arms: np.ndarray, n: int, start: int) -> np.ndarray:
    """Monte-Carlo P_F of ``arms`` from pulls ``start .. start + n - 1``."""
    js = np.arange(start, start + n, dtype=np.int64)
    out = np.empty(arms.size)
    for i, a in enumerate(arms):
        out[i] = sampler.pull(np.full(n, a, dtype=np.int64), js).mean()
    return out


def mesh_object_study(
    spec: str,
    *,
    noise: float = 1.0,
    n_grasps: int = 1000,
    spread: int = 20,
    trials: int = 10,
    baseline_trials: int = 20,
    pulls: int = 10_000,
    screen_samples: int = 100,
    random_picks: int = 5,
    refine_samples: int = 1000,
    seed: int = 0,
    config: TrialConfig | None = None,
    settings: MeshSettings | None = None,
) -> dict:
    """One mesh's rows of the experiment (see the module docstring).

    Parameters
    ----------
    spec : str
        Mesh file.
    noise : float
        Factor on the mesh model's default deviations (:func:`scaled_mesh_noise`).
    n_grasps, spread, trials, baseline_trials, pulls, screen_samples, refine_samples : int
    random_picks : int
    seed : int
    config : TrialConfig, optional
    settings : MeshSettings, optional

    Returns
    -------
    dict
        As :func:`mabgrasp.physics.experiment.object_study`, with ``kind`` "mesh".
    """
    from mabgrasp.physics.mesh_adapter import ferrari_canny_3d, mesh_scene_of, nominal_closure

    cfg = config or TrialConfig()
    t0 = time.perf_counter()
    model = study_model(spec, noise, n_grasps, seed)
    sampler = model.sampler(seed)
    screen = sampler.brute_force(screen_samples)
    chosen = pick_spread(screen, spread)
    t1 = time.perf_counter()
    picks = policy_picks(model, pulls, seed)
    rand = random_arms(model.n_arms, random_picks, seed)
    closure = nominal_closure(model)
    picks["nominal"] = nominal_choice(closure, seed)
    eps = ferrari_canny_3d(model)
    picks["ferrari_canny"] = int(np.argmax(eps))
    t2 = time.perf_counter()
    arms = studied_arms(chosen, picks, rand)
    refined = _p_f(sampler, arms, refine_samples, 1 << 30)
    p_of = {int(a): float(p) for a, p in zip(arms, refined, strict=True)}
    t3 = time.perf_counter()
    scene = mesh_scene_of(model, cfg, settings)

    def row(arm: int, n: int) -> dict:
        return trial_row(
            model,
            scene,
            arm,
            n,
            seed,
            p_of[int(arm)],
            screen_p_f=float(screen[arm]),
            nominal_closure=float(closure[arm]),
            epsilon=float(eps[arm]),
        )

    spread_rows, pick_rows = study_rows(row, chosen, picks, rand, trials, baseline_trials)
    t4 = time.perf_counter()
    return {
        "kind": "mesh",
        "shape": str(spec),
        "noise": float(noise),
        "pieces": len(scene.obj.pieces),
        "candidates": int(model.n_arms),
        "nominal_in_closure": int(closure.sum()),
        "spread": spread_rows,
        "picks": pick_rows,
        "seconds": {
            "screen": t1 - t0,
            "plan": t2 - t1,
            "refine": t3 - t2,
            "simulate": t4 - t3,
            "trials": len(chosen) * trials + (len(picks) + len(rand)) * baseline_trials,
        },
    }
