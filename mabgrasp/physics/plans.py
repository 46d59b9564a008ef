"""Plans as the physics check reads them: their files, their provenance, and the
grasp problem rebuilt from them.

A plan is what ``mabgrasp plan SHAPE --json`` printed (one JSON object) or a
line of a result store. Its grasp problem is rebuilt from the recorded shape
and settings and checked against the plan (the shape file's sha256, the chosen
grasp's jaws) before its grasp is simulated.
"""

from __future__ import annotations

import json
from pathlib import Path

from mabgrasp.errors import SimulationError

__all__ = ["check_unchanged", "provenance", "read_plans", "rebuild_problem", "simulate_plan"]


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
    from mabgrasp.config.resolve import model_settings, resolve

    spec = plan["shape"]
    changed = check_unchanged(plan, allow_changed)
    settings = plan.get("settings")
    cfg = resolve(file=model_settings(settings)) if settings else resolve("stated")
    problem = configured_problem(cfg, spec)
    result = plan["result"]
    arm = int(result["best_arm"])
    if not 0 <= arm < problem.n_arms:
        raise SimulationError(f"the plan's grasp {arm} is not a candidate of the rebuilt problem")
    # The chosen grasp's jaws (planar) or centre (mesh) must be the plan's.
    key = "j1" if result.get("j1") is not None else "center"
    if not changed and result.get(key) is not None:
        g = problem.grasp(arm)
        if key not in g or not np.allclose(g[key], result[key], atol=1e-6):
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
