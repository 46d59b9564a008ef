"""Bernoulli bandits: posteriors, policies, Gittins indices and stopping rules."""

from mabgrasp.bandits.best_arm import KLLUCB, BayesUCB
from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import (
    GittinsIndexPolicy,
    IterativePruning,
    Policy,
    SequentialHalving,
    UniformAllocation,
)
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.registry import POLICY_NAMES, make_policy, make_policy_with
from mabgrasp.bandits.stopping import AnyOf, Budget, IntervalWidth, Separation, StoppingRule
from mabgrasp.bandits.synthetic import BernoulliArms
from mabgrasp.bandits.thompson import ThompsonSampling, TopTwoThompson


def gittins_index(alpha, beta, gamma, **kwargs):
    """Beta–Bernoulli Gittins index; see :func:`mabgrasp.bandits.gittins.gittins_index`."""
    from mabgrasp.bandits.gittins import gittins_index as _gi

    return _gi(alpha, beta, gamma, **kwargs)


__all__ = [
    "BetaPosterior", "argmax_random_tie", "KLLUCB", "POLICY_NAMES", "BayesUCB",
    "GittinsIndexPolicy", "IterativePruning", "Policy", "SequentialHalving", "ThompsonSampling",
    "TopTwoThompson", "UniformAllocation", "make_policy", "AnyOf", "Budget", "IntervalWidth",
    "Separation", "StoppingRule", "BernoulliArms", "gittins_index", "PolicyContext",
    "make_policy_with",
]
