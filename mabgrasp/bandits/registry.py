"""The one registry of policy names.

The CLI's choices, the distributed layer and the experiments all read
:data:`POLICY_NAMES` and build policies with :func:`make_policy`. A new policy
is one line in :data:`_POLICIES`: its name, module and class.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from mabgrasp.errors import ConfigError

if TYPE_CHECKING:
    from mabgrasp.bandits.policies import Policy

#: name -> (module, class); the order is the order the CLI lists them in.
_POLICIES = {
    "thompson": ("mabgrasp.bandits.thompson", "ThompsonSampling"),
    "gittins": ("mabgrasp.bandits.policies", "GittinsIndexPolicy"),
    "uniform": ("mabgrasp.bandits.policies", "UniformAllocation"),
    "pruning": ("mabgrasp.bandits.policies", "IterativePruning"),
    "ttts": ("mabgrasp.bandits.thompson", "TopTwoThompson"),
    "bayes-ucb": ("mabgrasp.bandits.best_arm", "BayesUCB"),
    "kl-lucb": ("mabgrasp.bandits.best_arm", "KLLUCB"),
    "halving": ("mabgrasp.bandits.policies", "SequentialHalving"),
    "ucb": ("mabgrasp.bandits.ucb", "UCB"),
    "thompson-corr": ("mabgrasp.bandits.correlated", "CorrelatedThompson"),
    "ttts-corr": ("mabgrasp.bandits.correlated", "CorrelatedTopTwo"),
    "dexnet": ("mabgrasp.bandits.correlated", "DexNetCorrelated"),
}

#: Every policy name, in the CLI's order.
POLICY_NAMES = tuple(_POLICIES)


def policy_class(name: str) -> type[Policy]:
    """The class registered under ``name``; :class:`ConfigError` if there is none."""
    if name not in _POLICIES:
        raise ConfigError(f"unknown policy {name!r}; choose from {', '.join(POLICY_NAMES)}")
    module, cls = _POLICIES[name]
    return getattr(importlib.import_module(module), cls)


def make_policy(name: str, **kwargs):
    """A fresh policy by name, with its keyword parameters (``gamma=0.99``, ...)."""
    return policy_class(name)(**kwargs)


def make_policy_with(name: str, options: dict):
    """A policy by name, given the shared options of a front end (the CLI's
    ``--gamma``, ...): each policy takes those it lists in ``options``, so no
    caller special-cases a name."""
    cls = policy_class(name)
    return cls(**{k: v for k, v in options.items() if k in cls.options and v is not None})


def _canonical(value):
    """A plain, deterministic form of a parameter value (None if it has none)."""
    import dataclasses
    import math

    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, tuple | list):
        items = [_canonical(v) for v in value]
        return None if any(i is _OPAQUE for i in items) else tuple(items)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (
            type(value).__name__,
            tuple((f.name, _canonical(getattr(value, f.name))) for f in dataclasses.fields(value)),
        )
    return _OPAQUE


#: Marks a value with no plain form (an array, a table): left out of the key.
_OPAQUE = object()


def policy_params(name: str, kwargs=()) -> tuple:
    """Everything that determines a policy's decisions, defaults filled in.

    The constructor's signature (and its parents' where it passes ``**kwargs``
    on) gives every parameter's value, the defaults not in ``kwargs``
    included; the attributes of a fresh instance add what the constructor
    derives from them (the correlated policies' default kernel, the top-two
    re-draw cap). Values without a plain form (arrays, prebuilt tables) are
    left out. Used as the policy's part of every cache key
    (:mod:`mabgrasp.version`), so a changed default is a changed key.

    Parameters
    ----------
    name : str
        A registered policy name.
    kwargs : dict or tuple of (key, value) pairs

    Returns
    -------
    tuple
        ``(name, parameters, attributes)``, each a sorted tuple of pairs.
    """
    import inspect

    cls = policy_class(name)
    given = dict(kwargs)
    params: dict = {}
    for c in cls.__mro__:
        if c is object or "__init__" not in vars(c):
            continue
        more = False
        for p in list(inspect.signature(vars(c)["__init__"]).parameters.values())[1:]:
            if p.kind is p.VAR_KEYWORD:
                more = True
            elif p.kind is not p.VAR_POSITIONAL and p.default is not p.empty:
                params.setdefault(p.name, p.default)
        if not more:
            break
    params.update(given)
    policy = cls(**given)
    attrs: dict = {}
    for c in reversed(cls.__mro__[:-1]):
        attrs.update(
            {
                k: v
                for k, v in vars(c).items()
                if not k.startswith("__")
                and not callable(v)
                and not isinstance(v, property | classmethod | staticmethod)
            }
        )
    attrs.update(vars(policy))

    def plain(d: dict) -> tuple:
        out = ((k, _canonical(v)) for k, v in sorted(d.items()))
        return tuple((k, v) for k, v in out if v is not _OPAQUE)

    return name, plain(params), plain(attrs)
