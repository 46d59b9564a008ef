"""``mabgrasp simulate RESULT`` and the ``plan --simulate N`` hook.

``RESULT`` is what ``mabgrasp plan SHAPE --json`` printed (one JSON object) or
a result store of ``mabgrasp plan DIR --out results.jsonl`` (one record a
line). The object's grasp problem is rebuilt from the recorded shape and
settings, checked against the plan (the shape file's sha256, the chosen
grasp's jaws), and its chosen grasp run ``--trials`` times in MuJoCo. The
output is the plan with a ``simulated`` object
(:class:`~mabgrasp.physics.simulate.Simulation`).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from mabgrasp.errors import ConfigError
from mabgrasp.physics.plans import (
    check_unchanged,
    read_plans,
    rebuild_problem,
    simulate_plan,
)

__all__ = ["register"]


def _trial_config(args):
    from mabgrasp.physics.config import TrialConfig

    kw = {
        k: getattr(args, k)
        for k in ("grip_force", "thickness", "cell_size")
        if getattr(args, k) is not None
    }
    return TrialConfig(**kw)


def describe(sim: dict) -> str:
    """One line of a ``simulated`` object."""
    reasons = ", ".join(f"{k} {v}" for k, v in sim["reasons"].items())
    return (
        f"simulated: {sim['successes']}/{sim['trials']} held ({100 * sim['rate']:.0f}%, "
        f"{100 * sim['level']:.0f}% CI [{sim['ci_low']:.2f}, {sim['ci_high']:.2f}], "
        f"Clopper-Pearson; {reasons}) in {sim['engine']}"
    )


def cmd_simulate(args) -> int:
    from mabgrasp.physics.engine import require_mujoco

    cfg = _trial_config(args)
    plans = read_plans(args.result)
    # Bad input first, then the engine: both fail before any work.
    for plan in plans:
        if "error" not in plan:
            check_unchanged(plan, args.allow_changed)
    require_mujoco()
    if args.ray and args.picture:
        raise ConfigError("--picture draws one trial here: drop --ray to save it")
    failed = 0
    for d in _answers(args, plans, cfg):
        if "error" in d:
            failed += 1
            print(f"{d['shape']}: not simulated ({d['error']})", file=sys.stderr)
            continue
        if args.picture:
            d["simulated"]["picture"] = _picture(d, cfg, args.picture)
        if args.json:
            print(json.dumps(d))
        else:
            print(f"{d['shape']}: grasp {d['best_arm']}, P_F {d['p_f']:.3f}")
            print(f"  {describe(d['simulated'])}")
            if d["simulated"]["shape_changed"]:
                print("  note: the shape file changed since the plan (--allow-changed)")
            if args.picture:
                print(f"  picture: {args.picture} ({d['simulated']['picture']} renderer)")
    return 1 if failed else 0


def _answers(args, plans: list[dict], cfg):
    """The checked plans, in order: here one after another, or as Ray tasks."""
    if args.ray:
        from mabgrasp.distributed.simulate import simulate_many

        yield from simulate_many(
            plans,
            args.trials,
            seed=args.seed,
            config=cfg,
            allow_changed=args.allow_changed,
            address=args.address,
            workers=args.workers,
        )
        return
    for plan in plans:
        if "error" in plan:
            yield {"shape": plan["shape"], "error": plan["error"]}
        else:
            yield simulate_plan(
                plan, args.trials, seed=args.seed, config=cfg, allow_changed=args.allow_changed
            )


def _picture(d: dict, cfg, path: str) -> str:
    from mabgrasp.physics.mesh_adapter import is_mesh, mesh_scene_of, mesh_trial_poses
    from mabgrasp.physics.render import trial_strip
    from mabgrasp.physics.scene import build_scene
    from mabgrasp.physics.simulate import TRIAL_START, object_geometry, trial_poses

    plan = {"shape": d["shape"], "settings": d.get("settings"), "result": d}
    problem, _, _ = rebuild_problem(plan, allow_changed=True)
    arm, seed = int(d["best_arm"]), d["simulated"]["seed"]
    if is_mesh(problem):
        scene = mesh_scene_of(problem, cfg)
        pose = mesh_trial_poses(problem, arm, 1, seed, TRIAL_START)[0]
    else:
        scene = build_scene(object_geometry(problem, cfg), cfg)
        pose = trial_poses(problem, arm, 1, seed, cfg)[0]
    kind, _ = trial_strip(
        scene, pose, path, title=f"{Path(d['shape']).stem} grasp {d['best_arm']} trial 0:"
    )
    return kind


def check_simulate_option(args, scheme: str = "serial") -> None:
    """Fail before planning when ``plan --simulate`` cannot run (``scheme``: the
    plan's ``execution.scheme``)."""
    if getattr(args, "simulate", None):
        from mabgrasp.physics.engine import require_mujoco

        if scheme != "serial" or args.more_shapes or Path(args.shape).is_dir() or args.out:
            raise ConfigError(
                "--simulate checks one plan: plan a single shape, or run "
                "mabgrasp simulate on the result file"
            )
        require_mujoco()


def simulate_after_plan(args, problem, result, d: dict) -> None:
    """``plan --simulate N``: add ``simulated`` to ``d`` (and print it without --json)."""
    from mabgrasp.physics.config import TrialConfig
    from mabgrasp.physics.simulate import simulate_grasp

    sim = simulate_grasp(
        problem, result.best_arm, args.simulate, seed=result.seed, config=TrialConfig()
    )
    d["simulated"] = {**sim.to_dict(), "shape_changed": False}


def register(sub) -> None:
    """Add ``simulate`` to the ``mabgrasp`` subcommands."""
    from mabgrasp.cli.argtypes import positive_float, positive_int

    p = sub.add_parser(
        "simulate",
        help='physics check of planned grasps in MuJoCo (needs pip install "mabgrasp[sim]")',
    )
    p.add_argument("result", help="a plan's --json output, or a result store (JSONL)")
    p.add_argument("--trials", type=positive_int, default=20, help="trials per plan (20)")
    p.add_argument("--seed", type=int, default=None, help="seed of the draws (the plan's)")
    p.add_argument(
        "--allow-changed",
        action="store_true",
        help="simulate even if the shape file changed since the plan (said so)",
    )
    p.add_argument(
        "--picture", metavar="PNG", default=None, help="save a strip of frames of the first trial"
    )
    p.add_argument("--grip-force", type=positive_float, default=None, help="newtons (10)")
    p.add_argument(
        "--thickness", type=positive_float, default=None, help="prism height in metres (0.03)"
    )
    p.add_argument(
        "--cell-size", type=positive_float, default=None, help="metres per grid cell (0.0025)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object per plan")
    p.add_argument(
        "--ray",
        action="store_true",
        help="check the plans as Ray tasks (a result store of many objects)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --ray: Ray cluster to join (default: start a local one)",
    )
    p.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="with --ray: plans checked at once (default: the cluster's CPUs)",
    )
    p.set_defaults(func=cmd_simulate)
