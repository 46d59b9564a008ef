"""The one registry of policy names.

The CLI's choices, the distributed layer and the experiments all read
:data:`POLICY_NAMES` and build policies with :func:`make_policy`. A new policy
is one line in :data:`_POLICIES`: its name, module and class.
"""

from __future__ import annotations

import importlib

from mabgrasp.errors import ConfigError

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
}

#: Every policy name, in the CLI's order.
POLICY_NAMES = tuple(_POLICIES)


def policy_class(name: str) -> type:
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
