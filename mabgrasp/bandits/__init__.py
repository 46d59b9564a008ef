"""Bernoulli bandits: posteriors, policies, Gittins indices and stopping rules.

The names below load on first use (PEP 562), so that importing one light
module of the package (``bandits.registry``, which the command-line parser
reads for its ``--policy`` choices) does not load numba and every policy.
"""

from __future__ import annotations

import importlib

#: Public name -> the module that defines it.
_LAZY = {
    "KLLUCB": "best_arm",
    "BayesUCB": "best_arm",
    "PolicyContext": "context",
    "FusedForm": "fused_form",
    "FusedPolicy": "fused_form",
    "GittinsIndexPolicy": "policies",
    "IterativePruning": "policies",
    "Policy": "policies",
    "SequentialHalving": "policies",
    "UniformAllocation": "policies",
    "BetaPosterior": "posterior",
    "argmax_random_tie": "posterior",
    "POLICY_NAMES": "registry",
    "make_policy": "registry",
    "build_policy": "registry",
    "check_policy_params": "registry",
    "AnyOf": "stopping",
    "Budget": "stopping",
    "IntervalWidth": "stopping",
    "Separation": "stopping",
    "StoppingRule": "stopping",
    "BernoulliArms": "synthetic",
    "ThompsonSampling": "thompson",
    "TopTwoThompson": "thompson",
}


def gittins_index(alpha, beta, gamma, **kwargs):
    """Beta–Bernoulli Gittins index; see :func:`mabgrasp.bandits.gittins.gittins_index`."""
    from mabgrasp.bandits.gittins import gittins_index as _gi

    return _gi(alpha, beta, gamma, **kwargs)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [*_LAZY, "gittins_index"]
