"""``mabgrasp.plan``: one front function over the two ways to specify a plan.

From keywords it is :func:`mabgrasp.planning.planner.plan`; from a
configuration (``config=``, a TOML file or a resolved configuration) it is
:func:`mabgrasp.config.build.plan_from_config`, the path of ``mabgrasp plan
--config``, jobs and datasets. This module sits above both, so ``planning``
never imports ``config`` (which imports ``planning``).
"""

from __future__ import annotations

from typing import Any

from mabgrasp.errors import ConfigError

__all__ = ["plan"]

#: Keywords of the keyword path -> the configuration key that sets the same.
CONFIG_KEYS = {
    "policy": "policy.name",
    "policy_params": "policy.params",
    "n_grasps": "problem.n_grasps",
    "seed": "problem.seed",
    "grid_size": "problem.grid_size",
    "crn": "sampling.crn",
    "init_pulls": "experiment.init_pulls",
    "max_pulls": "stopping.max_pulls",
    "epsilon": "stopping.epsilon",
    "rule": "stopping.rule",
    "verify_pulls": "stopping.verify_pulls",
}


def plan(shape_or_problem: Any, policy: Any = None, *, config: Any = None,
         progress: bool = False, **options: Any) -> Any:
    """Plan a grasp: from keywords, or from a configuration.

    Parameters
    ----------
    shape_or_problem : str, Path, Shape or GraspModel
        A built-in shape name, an image or mesh path, a
        :class:`~mabgrasp.planar.shapes.Shape` or a ready grasp model.
    policy : str or Policy, optional
        One of ``mabgrasp.bandits.POLICY_NAMES`` or a policy object (default
        Thompson sampling); not with ``config``.
    config : str, Path or ResolvedConfig, optional
        Plan from this configuration: a TOML file, read as ``mabgrasp plan
        SHAPE --config FILE`` reads it (protocol ``stated`` unless it names
        one), or a :class:`~mabgrasp.config.resolve.ResolvedConfig`. The same
        seed gives the command's answer (best arm, P_F, pulls), in this
        process or on the Ray scheme its ``[execution]`` names.
    progress : bool
        tqdm progress bar.
    **options
        Without ``config``: the keywords of
        :func:`mabgrasp.planning.planner.plan` (``n_grasps``, ``max_pulls``,
        ``epsilon``, ``rule``, ``seed``, ``crn``, ``check_every``,
        ``init_pulls``, ``verify_pulls``, ``policy_params`` and the model's
        own options such as ``grid_size``).

    Returns
    -------
    PlanResult

    Raises
    ------
    ConfigError
        ``config`` with ``policy`` or any of ``options`` (the configuration
        is the whole specification: set them there), or a bad configuration.
    """
    if config is None:
        from mabgrasp.planning.planner import plan as plan_keywords

        return plan_keywords(shape_or_problem, "thompson" if policy is None else policy,
                             progress=progress, **options)
    given = (["policy"] if policy is not None else []) + sorted(options)
    if given:
        named = ", ".join(f"{k} ({CONFIG_KEYS[k]})" if k in CONFIG_KEYS else k for k in given)
        raise ConfigError(f"mabgrasp.plan with config= takes the whole plan from the "
                          f"configuration: drop {named}, or set them in it")
    from mabgrasp.config.build import plan_from_config

    return plan_from_config(shape_or_problem, config, progress=progress)
