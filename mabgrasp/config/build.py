"""Planning one object from a resolved configuration (:mod:`mabgrasp.config.resolve`).

The one path from a :class:`~mabgrasp.config.resolve.ResolvedConfig` (protocol, file and
flags already applied) to a plan: ``mabgrasp plan`` of one object, every
object of a dataset (:mod:`mabgrasp.dataset.tasks`) and ``mabgrasp.plan(...,
config=...)`` (:func:`plan_from_config`) go through it, so a setting means
the same on all of them.
"""

from __future__ import annotations

__all__ = [
    "configured_policy",
    "configured_policy_params",
    "configured_problem",
    "plan_configured",
    "plan_from_config",
    "plan_spec",
    "policy_kwargs",
]


def policy_kwargs(cfg) -> dict:
    """The constructor keywords of the policy ``cfg`` names.

    ``cfg.policy.params`` over the settings the policy class declares in its
    ``config_defaults`` (pruning's period and fraction from ``[experiment]``):
    no policy's parameter is named here, so adding one touches its own file.
    """
    from mabgrasp.bandits.registry import policy_class

    out = {}
    for param, where in policy_class(cfg.policy.name).config_defaults:
        section, key = where.split(".")
        out[param] = getattr(cfg.section(section), key)
    out.update(cfg.policy.params)
    return out


def configured_policy(cfg):
    """The policy ``cfg`` names, with its :func:`policy_kwargs`."""
    from mabgrasp.bandits.registry import build_policy

    return build_policy(cfg.policy.name, policy_kwargs(cfg))


def configured_policy_params(cfg) -> tuple:
    """:func:`~mabgrasp.bandits.registry.policy_params` of :func:`configured_policy`
    (every default of the policy filled in), for the result store's key."""
    from mabgrasp.bandits.registry import policy_params

    return policy_params(cfg.policy.name, policy_kwargs(cfg))


def configured_problem(cfg, shape_spec):
    """The grasp model of ``shape_spec`` (an image path or a built-in name: planar;
    a mesh file: 3D), chosen by :func:`mabgrasp.models.registry.build_model`."""
    from mabgrasp.models.registry import build_model

    return build_model(shape_spec, cfg)


def plan_configured(cfg, shape_spec, *, progress: bool = False, problem=None):
    """Plan ``shape_spec`` in this process (the serial planner).

    Returns
    -------
    problem : GraspProblem
    result : PlanResult
    posterior : BetaPosterior
        Every arm's posterior at the end (for the ``--top`` grasps).
    """
    from mabgrasp.planning.planner import Planner, build_stopping

    proto, stop = cfg.protocol, cfg.stopping
    if problem is None:
        problem = configured_problem(cfg, shape_spec)
    seed = proto.problem.seed
    planner = Planner(
        problem.sampler(seed, crn=proto.sampling.crn),
        configured_policy(cfg),
        build_stopping(stop.max_pulls, stop.epsilon or None, stop.rule),
        seed=seed,
        progress=progress,
        init_pulls=proto.experiment.init_pulls,
        verify_pulls=stop.verify_pulls,
    )
    return problem, planner.run(), planner.posterior


def plan_spec(cfg, shape_spec, *, progress: bool = False, address: str | None = None):
    """Plan ``shape_spec`` where ``cfg.execution`` says: :func:`plan_configured`
    for ``serial``, else :func:`mabgrasp.distributed.plan_distributed` with the
    same model, policy (its parameters and protocol defaults) and stopping rule.

    Parameters
    ----------
    cfg : ResolvedConfig
    shape_spec : str or GraspModel
    progress : bool
    address : str, optional
        Ray cluster of a distributed scheme (default: this process's, else a
        local instance).

    Returns
    -------
    problem : GraspModel
    result : PlanResult
    posterior : BetaPosterior or None
        None for a distributed scheme (the coordinator keeps it).

    Raises
    ------
    ConfigError
        A distributed scheme with the protocol's initial sweep (``init_pulls``),
        which only the serial planner makes.
    """
    from mabgrasp.errors import ConfigError

    ex = cfg.execution
    if ex.scheme == "serial":
        return plan_configured(cfg, shape_spec, progress=progress)
    proto, stop = cfg.protocol, cfg.stopping
    if proto.experiment.init_pulls:
        # The distributed schemes have no initial sweep; planning without it
        # would silently be another experiment than the protocol names.
        raise ConfigError(
            f"init_pulls = {proto.experiment.init_pulls} (protocol "
            f"{proto.name!r}) needs the serial planner: drop --parallel "
            "(execution.scheme) or set --init-pulls 0"
        )
    from mabgrasp.distributed import plan_distributed

    problem = configured_problem(cfg, shape_spec)
    result = plan_distributed(
        problem,
        configured_policy(cfg),
        scheme=ex.scheme,
        workers=ex.workers,
        arms_per_round=ex.arms,
        max_pulls=stop.max_pulls,
        epsilon=stop.epsilon or None,
        rule=stop.rule,
        seed=proto.problem.seed,
        address=address,
        crn=proto.sampling.crn,
        progress=progress,
        verify_pulls=stop.verify_pulls,
    )
    return problem, result, None


def plan_from_config(shape_spec, config, *, progress: bool = False):
    """Plan ``shape_spec`` from a configuration, as ``mabgrasp plan SHAPE --config
    FILE`` does: the same resolution (protocol ``stated`` unless the file
    names one) and :func:`plan_spec`, so the same seed gives the same best
    arm, P_F and pulls.

    Parameters
    ----------
    shape_spec : str, Path or GraspModel
    config : str, Path or ResolvedConfig
        A TOML file (:func:`~mabgrasp.config.resolve.resolve`), or a resolved
        configuration used as it is.
    progress : bool

    Returns
    -------
    PlanResult

    Raises
    ------
    ConfigError
        The file is missing or invalid, or ``config`` is neither a path nor
        a :class:`~mabgrasp.config.resolve.ResolvedConfig`.
    """
    from pathlib import Path

    from mabgrasp.config.resolve import ResolvedConfig, resolve
    from mabgrasp.errors import ConfigError

    if isinstance(config, str | Path):
        cfg = resolve(None, config, None, default_protocol="stated")
    elif isinstance(config, ResolvedConfig):
        cfg = config
    else:
        raise ConfigError(f"config must be a TOML file or a ResolvedConfig, got "
                          f"{type(config).__name__}")
    if isinstance(shape_spec, Path):
        shape_spec = str(shape_spec)
    return plan_spec(cfg, shape_spec, progress=progress)[1]
