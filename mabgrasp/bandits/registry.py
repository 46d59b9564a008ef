"""The one registry of policy names.

The CLI's choices, the distributed layer and the experiments all read
:data:`POLICY_NAMES` and build policies with :func:`make_policy`. A new policy
is one line in :data:`_POLICIES`: its name, module and class.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable, Mapping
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


def make_policy(name: str, **kwargs) -> Policy:
    """A fresh policy by name, with its keyword parameters (``gamma=0.99``, ...)."""
    return policy_class(name)(**kwargs)


def policy_signature(name: str) -> dict:
    """Every keyword parameter the policy ``name`` takes, with its default.

    Read off the constructor's own signature, and its parents' where it
    passes ``**kwargs`` on (the correlated top-two policy takes its parent's
    kernel parameters so).

    Returns
    -------
    dict
        ``{parameter: inspect.Parameter}`` in signature order; a parameter
        without a default has ``inspect.Parameter.empty`` as its default.
    """
    import inspect

    out: dict = {}
    for c in policy_class(name).__mro__:
        if c is object or "__init__" not in vars(c):
            continue
        more = False
        for p in list(inspect.signature(vars(c)["__init__"]).parameters.values())[1:]:
            if p.kind is p.VAR_KEYWORD:
                more = True
            elif p.kind is not p.VAR_POSITIONAL:
                out.setdefault(p.name, p)
        if not more:
            break
    return out


def _accepted(name: str) -> str:
    sig = policy_signature(name)
    if not sig:
        return f"policy {name!r} takes no parameters"
    shown = (k if p.default is p.empty else f"{k}={p.default!r}" for k, p in sig.items())
    return f"policy {name!r} takes {', '.join(shown)}"


def _pairs(params: Mapping | Iterable) -> dict:
    """A mapping or an iterable of ``(key, value)`` pairs as a dict."""
    return dict(params.items() if isinstance(params, Mapping) else params)


def check_policy_params(name: str, params: Mapping | Iterable = ()) -> tuple:
    """``params`` bound to the policy's own constructor, checked by building it.

    Parameters
    ----------
    name : str
        A registered policy name.
    params : mapping or iterable of (key, value) pairs
        Keyword parameters of the policy's ``__init__`` (``{"gamma": 0.99}``).

    Returns
    -------
    tuple of (str, value)
        ``params`` sorted by key (the canonical form a frozen spec holds).

    Raises
    ------
    ConfigError
        A key the constructor does not take, or a value it refuses; the
        message names the policy and the parameters it accepts.
    """
    given = _pairs(params)
    sig = policy_signature(name)
    unknown = sorted(set(given) - set(sig))
    if unknown:
        raise ConfigError(f"unknown parameter {', '.join(unknown)}: {_accepted(name)}")
    try:
        policy_class(name)(**given)
    except ConfigError as exc:
        raise ConfigError(f"policy {name!r}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"policy {name!r}: {exc} ({_accepted(name)})") from None
    return tuple(sorted(given.items()))


def build_policy(policy: str | Policy, params: Mapping | Iterable = ()) -> Policy:
    """The policy of ``policy`` (a registered name or a built policy) with ``params``.

    The one way every front end builds a policy: :func:`mabgrasp.plan`,
    :func:`~mabgrasp.distributed.plan_distributed` and the configured plans
    (:mod:`mabgrasp.config.build`) all call it, so a parameter means the same
    on each.

    Parameters
    ----------
    policy : str or Policy
    params : mapping or iterable of (key, value) pairs
        Keyword parameters of a named policy (:func:`check_policy_params`);
        must be empty for a built policy.

    Raises
    ------
    ConfigError
        An unknown name or parameter, a bad value, or parameters beside a
        built policy.
    """
    from mabgrasp.bandits.policies import Policy

    given = _pairs(params)
    if isinstance(policy, Policy):
        if given:
            raise ConfigError(
                f"policy parameters {sorted(given)} need a policy name, "
                f"not a built {type(policy).__name__}"
            )
        return policy
    if not isinstance(policy, str):
        raise ConfigError(f"policy must be a name or a Policy, got {type(policy).__name__}")
    return make_policy(policy, **dict(check_policy_params(policy, given)))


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


def policy_params(name: str, kwargs: Mapping | Iterable = ()) -> tuple:
    """Everything that determines a policy's decisions, defaults filled in.

    The constructor's signature (and its parents' where it passes ``**kwargs``
    on) gives every parameter's value, the defaults not in ``kwargs``
    included; the attributes of a fresh instance add what the constructor
    derives from them (the correlated policies' default kernel, the top-two
    re-draw cap). Values without a plain form (arrays, prebuilt tables) are
    left out, and so are the parameters the class declares in ``key_exempt``
    (where a cache lives: they change no decision). Used as the policy's part of every cache key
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
    cls = policy_class(name)
    given = _pairs(kwargs)
    params = {k: p.default for k, p in policy_signature(name).items() if p.default is not p.empty}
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

    exempt = set(cls.key_exempt)

    def plain(d: dict) -> tuple:
        out = ((k, _canonical(v)) for k, v in sorted(d.items()) if k not in exempt)
        return tuple((k, v) for k, v in out if v is not _OPAQUE)

    return name, plain(params), plain(attrs)
