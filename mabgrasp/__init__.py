"""mabgrasp: multi-armed-bandit grasp planning for planar objects under uncertainty.

Implements and extends Laskey, Mahler, McCarthy, Pokorny, Patil, van den Berg,
Kragic, Abbeel and Goldberg, "Multi-Armed Bandit Models for 2D Grasp Planning
with Uncertainty" (IEEE CASE 2015).

Quick start::

    import mabgrasp
    result = mabgrasp.plan("fish", policy="thompson", max_pulls=10_000, seed=0)
    print(result.best_arm, result.p_f, result.ci_low, result.ci_high)
"""

from mabgrasp.dataset import PlanConfig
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
from mabgrasp.planner import Planner, PlanResult, plan
from mabgrasp.problem import GraspProblem, build_problem
from mabgrasp.shapes import builtin_names, builtin_shape, load_dataset, load_shape
from mabgrasp.uncertainty import Uncertainty

__version__ = "0.1.0"

__all__ = [
    "AuthError", "ClusterError", "ConfigError", "DatasetError", "GittinsError", "JobError",
    "MabgraspError", "ShapeError", "Planner", "PlanResult", "plan", "GraspProblem",
    "build_problem", "builtin_names", "builtin_shape", "load_dataset", "load_shape",
    "Uncertainty", "Client", "plan_many", "PlanConfig", "__version__",
]


def __getattr__(name):
    # The job client and plan_many pull in Ray; import them only when asked for.
    if name == "Client":
        from mabgrasp.jobs.client import Client

        return Client
    if name == "plan_many":
        from mabgrasp.distributed.objects import plan_many

        return plan_many
    raise AttributeError(f"module 'mabgrasp' has no attribute {name!r}")
