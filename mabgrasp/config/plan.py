"""The plan's own sections of a configuration: ``[policy]``, ``[stopping]`` and
``[execution]`` (the protocol's are in :mod:`mabgrasp.config.presets`).

A policy's parameters are its constructor's own, bound to its signature by
:func:`mabgrasp.bandits.registry.check_policy_params`: nothing here names one.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from mabgrasp.bandits.registry import POLICY_NAMES
from mabgrasp.errors import ConfigError, check_int, check_real

__all__ = [
    "POLICIES",
    "RULES",
    "SCHEMES",
    "ExecutionSettings",
    "PolicySettings",
    "StoppingSettings",
]

#: Policies ``mabgrasp plan`` can run.
POLICIES = POLICY_NAMES

#: Stopping rules used with ``epsilon``.
RULES = ("interval", "separation")


def _plain(key: str, value):
    """A policy parameter as TOML holds it: a bool, number or string, or an array
    of them (a tuple)."""
    if isinstance(value, list | tuple):
        return tuple(_plain(key, v) for v in value)
    if isinstance(value, bool | int | float | str):
        return value
    raise ConfigError(
        f"params.{key} must be a TOML value (a number, string, boolean or "
        f"array), got {type(value).__name__}; pass a built policy instead"
    )


@dataclass(frozen=True)
class PolicySettings:
    """The bandit policy of a plan: its name and its own parameters.

    Parameters
    ----------
    name : str
        One of :data:`POLICIES` (default Thompson sampling).
    params : mapping or tuple of (key, value) pairs
        Keyword parameters of the policy's constructor (``[policy.params]``,
        ``--policy-param KEY=VALUE``), checked against its own signature
        (:func:`~mabgrasp.bandits.registry.check_policy_params`); stored as
        pairs sorted by key. Parameters left out take the policy's default,
        or, for those the policy declares in ``config_defaults``, the
        protocol's setting (pruning's period and fraction: ``[experiment]``).
    """

    name: str = "thompson"
    params: tuple = ()

    def __post_init__(self) -> None:
        from mabgrasp.bandits.registry import check_policy_params

        if self.name not in POLICIES:
            raise ConfigError(f"name must be one of {', '.join(POLICIES)}, got {self.name!r}")
        params = self.params
        if not isinstance(params, Mapping):
            try:
                params = dict(params)
            except (TypeError, ValueError):
                raise ConfigError(f"params must be a table of keys, got {self.params!r}") from None
        plain = {k: _plain(k, v) for k, v in params.items()}
        if plain:
            try:
                plain = dict(check_policy_params(self.name, plain))
            except ConfigError as exc:
                raise ConfigError(f"params: {exc}") from None
        object.__setattr__(self, "params", tuple(sorted(plain.items())))


@dataclass(frozen=True)
class StoppingSettings:
    """When a plan stops.

    Parameters
    ----------
    max_pulls : int
        Pull budget ``T_s`` (default 10,000).
    epsilon : float
        Also stop when ``rule`` fires at this width, in (0, 1); 0 (default) = off.
    rule : {"interval", "separation"}
        Eq. 5's interval width, or separation of the leader.
    verify_pulls : int
        After the plan, this many fresh samples of the returned grasp give its
        Clopper-Pearson interval (``verified`` in the result; not counted in
        ``max_pulls``; :mod:`mabgrasp.planning.verify`); 0 (default) = off.
    """

    max_pulls: int = 10_000
    epsilon: float = 0.0
    rule: str = "interval"
    verify_pulls: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_pulls", check_int("max_pulls", self.max_pulls, 1))
        object.__setattr__(self, "verify_pulls", check_int("verify_pulls", self.verify_pulls, 0))
        # 0 turns the interval rule off.
        object.__setattr__(
            self, "epsilon", check_real("epsilon", self.epsilon, 0.0, 1.0, high_open=True)
        )
        if self.rule not in RULES:
            raise ConfigError(f"rule must be one of {', '.join(RULES)}, got {self.rule!r}")


#: Where one object's plan runs: this process, or one of the Ray schemes
#: (:mod:`mabgrasp.distributed`).
SCHEMES = ("serial", "batch", "split")

#: ``arms_per_round`` of each Ray scheme when ``[execution]`` leaves it at 0.
DEFAULT_ARMS_PER_ROUND = {"batch": 8, "split": 2}


@dataclass(frozen=True)
class ExecutionSettings:
    """Where one object's plan runs (a dataset plans each object serially, its
    objects spread over Ray).

    Parameters
    ----------
    scheme : {"serial", "batch", "split"}
        ``serial`` (default): the planner in this process; ``batch``: ``M``
        arms a round, pulled by Ray workers; ``split``: the arms split into
        ``M`` subsets on Ray actors (``--parallel``).
    workers : int
        Ray worker actors of ``batch`` and ``split`` (default 2).
    arms_per_round : int
        ``M`` of ``batch`` (arms a round) and ``split`` (subsets); 0 (default)
        is the scheme's own default (batch 8, split 2).
    """

    scheme: str = "serial"
    workers: int = 2
    arms_per_round: int = 0

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"scheme must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")
        object.__setattr__(self, "workers", check_int("workers", self.workers, 1))
        object.__setattr__(
            self, "arms_per_round", check_int("arms_per_round", self.arms_per_round, 0)
        )

    @property
    def arms(self) -> int:
        """``M``, the scheme's default filled in (0 for ``serial``)."""
        return self.arms_per_round or DEFAULT_ARMS_PER_ROUND.get(self.scheme, 0)
