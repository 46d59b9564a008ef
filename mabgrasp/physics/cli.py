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

from mabgrasp.errors import ConfigError, SimulationError

__all__ = ["register", "provenance", "simulate_plan", "read_plans"]


def provenance(cfg, spec: str) -> dict:
    """``sha256`` of the shape file ("" for a built-in shape) and the resolved
    ``settings`` of a plan: what ``mabgrasp simulate`` needs to rebuild its problem."""
    import tomllib

    from mabgrasp.config.resolve import to_toml
    from mabgrasp.dataset.tasks import file_sha256

    p = Path(spec)
    return {
        "sha256": file_sha256(p) if p.is_file() else "",
        "settings": tomllib.loads(to_toml(cfg)),
    }


def _as_plan(d: object, where: str) -> dict:
    """A plan dict ``{shape, sha256, settings, result}`` from a JSON value."""
    if not isinstance(d, dict):
        raise SimulationError(f"{where} is not a plan result (a JSON object was expected)")
    if "result" in d and "path" in d:  # a result store's record
        if d.get("status") != "ok" or not isinstance(d.get("result"), dict):
            return {"shape": d["path"], "error": d.get("error") or "the plan failed"}
        settings = (d.get("config") or {}).get("settings")
        return {
            "shape": d["path"],
            "sha256": d.get("sha256"),
            "settings": settings,
            "result": d["result"],
        }
    if "best_arm" not in d or "shape" not in d:
        raise SimulationError(
            f"{where} is not a plan result (no best_arm and shape: write it "
            "with mabgrasp plan SHAPE --json or --out)"
        )
    return {
        "shape": d["shape"],
        "sha256": d.get("sha256"),
        "settings": d.get("settings"),
        "result": d,
    }


def read_plans(path: str) -> list[dict]:
    """The plans of a result file (see the module docstring).

    Raises
    ------
    SimulationError
        The file cannot be read or holds no plan.
    """
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise SimulationError(f"cannot read {path}: {exc}") from None
    try:
        return [_as_plan(json.loads(text), path)]
    except json.JSONDecodeError:
        pass
    plans = []
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            plans.append(_as_plan(json.loads(line), f"{path} line {i}"))
        except json.JSONDecodeError:
            raise SimulationError(f"{path} line {i} is not JSON: not a plan result") from None
    if not plans:
        raise SimulationError(f"{path} holds no plan")
    return plans


def check_unchanged(plan: dict, allow_changed: bool = False) -> bool:
    """Whether the plan's shape file changed since the plan (its sha256).

    Raises
    ------
    SimulationError
        It changed and ``allow_changed`` is False.
    """
    from mabgrasp.dataset.tasks import file_sha256

    spec = plan["shape"]
    recorded = plan.get("sha256")
    if not recorded:
        return False
    now = file_sha256(spec)
    if now != recorded and not allow_changed:
        raise SimulationError(
            f"{spec} has changed since it was planned (sha256 "
            f"{recorded[:12]}... then, {now[:12] or 'unreadable'}... now): "
            "plan it again, or pass --allow-changed"
        )
    return now != recorded


def rebuild_problem(plan: dict, *, allow_changed: bool = False):
    """The grasp problem a plan was made on, and whether its shape file changed.

    Raises
    ------
    SimulationError
        The shape file changed (sha256) and ``allow_changed`` is False, or the
        rebuilt problem's chosen grasp is not the plan's.
    """
    import numpy as np

    from mabgrasp.config.build import configured_problem
    from mabgrasp.config.resolve import resolve

    spec = plan["shape"]
    changed = check_unchanged(plan, allow_changed)
    cfg = resolve(file=plan["settings"]) if plan.get("settings") else resolve("stated")
    problem = configured_problem(cfg, spec)
    result = plan["result"]
    arm = int(result["best_arm"])
    if not 0 <= arm < problem.n_arms:
        raise SimulationError(f"the plan's grasp {arm} is not a candidate of the rebuilt problem")
    if not changed and result.get("j1") is not None:
        g = problem.grasp(arm)
        if not np.allclose(g["j1"], result["j1"], atol=1e-6):
            raise SimulationError(
                f"the rebuilt problem of {spec} does not match the plan (other "
                "settings or code version): its grasp's jaws differ"
            )
    return problem, cfg, changed


def simulate_plan(
    plan: dict, trials: int, *, seed: int | None = None, config=None, allow_changed: bool = False
) -> dict:
    """The plan's result dict with ``simulated`` added (see the module docstring)."""
    from mabgrasp.physics.simulate import simulate_grasp

    problem, cfg, changed = rebuild_problem(plan, allow_changed=allow_changed)
    result = plan["result"]
    s = seed if seed is not None else int(result.get("seed", cfg.protocol.problem.seed))
    sim = simulate_grasp(problem, int(result["best_arm"]), trials, seed=s, config=config)
    out = dict(result)
    out["shape"] = plan["shape"]
    # Provenance rides along, so the answer can be rebuilt again (a picture, a rerun).
    out.setdefault("sha256", plan.get("sha256"))
    out.setdefault("settings", plan.get("settings"))
    out["simulated"] = {**sim.to_dict(), "shape_changed": changed}
    return out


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
    from mabgrasp.physics.render import trial_strip
    from mabgrasp.physics.scene import build_scene
    from mabgrasp.physics.simulate import object_geometry, trial_poses

    plan = {"shape": d["shape"], "settings": d.get("settings"), "result": d}
    problem, _, _ = rebuild_problem(plan, allow_changed=True)
    scene = build_scene(object_geometry(problem, cfg), cfg)
    pose = trial_poses(problem, int(d["best_arm"]), 1, d["simulated"]["seed"], cfg)[0]
    kind, _ = trial_strip(
        scene, pose, path, title=f"{Path(d['shape']).stem} grasp {d['best_arm']} trial 0:"
    )
    return kind


def check_simulate_option(args) -> None:
    """Fail before planning when ``plan --simulate`` cannot run."""
    if getattr(args, "simulate", None):
        from mabgrasp.physics.engine import require_mujoco

        if args.parallel != "none" or args.more_shapes or Path(args.shape).is_dir() or args.out:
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
