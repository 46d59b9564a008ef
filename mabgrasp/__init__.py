"""mabgrasp: multi-armed-bandit grasp planning for planar objects under uncertainty.

Implements and extends Laskey, Mahler, McCarthy, Pokorny, Patil, van den Berg,
Kragic, Abbeel and Goldberg, "Multi-Armed Bandit Models for 2D Grasp Planning
with Uncertainty" (IEEE CASE 2015).

Quick start::

    import mabgrasp
    result = mabgrasp.plan("fish", policy="thompson", max_pulls=10_000, seed=0)
    print(result.best_arm, result.p_f, result.ci_low, result.ci_high)
    same = mabgrasp.plan("fish", config="my.toml")  # = mabgrasp plan fish --config my.toml

``import mabgrasp`` loads only the error types; the pipeline (numba, scipy,
OpenCV) and the job client (Ray) load on first use of a name below.
"""

from __future__ import annotations

import importlib

from mabgrasp.errors import (
    AuthError,
    ClusterError,
    ConfigError,
    DatasetError,
    GittinsError,
    JobError,
    MabgraspError,
    ShapeError,
)

__version__ = "0.1.0"

#: Public name -> module that defines it (imported on first access).
_LAZY = {
    "Planner": "mabgrasp.planning.planner",
    "plan": "mabgrasp.front",
    "PlanResult": "mabgrasp.planning.result",
    "GraspProblem": "mabgrasp.planar.problem",
    "build_problem": "mabgrasp.planar.problem",
    "builtin_names": "mabgrasp.planar.shapes",
    "builtin_shape": "mabgrasp.planar.shapes",
    "load_dataset": "mabgrasp.planar.shapes",
    "load_shape": "mabgrasp.planar.shapes",
    "Uncertainty": "mabgrasp.planar.uncertainty",
    "Client": "mabgrasp.jobs.client",
    "PlanConfig": "mabgrasp.dataset.tasks",
    "plan_many": "mabgrasp.dataset.run",
    "RESULTS_VERSION": "mabgrasp.version",
}

__all__ = [
    "AuthError", "ClusterError", "ConfigError", "DatasetError", "GittinsError", "JobError",
    "MabgraspError", "ShapeError", *_LAZY, "__version__",
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mabgrasp' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
