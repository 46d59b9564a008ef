"""A new fused policy is one module and one registry line: a tiny one, written
here, runs on both fused loops and agrees with its Python path pull for pull."""

from typing import NamedTuple

import numba
import numpy as np
import pytest
from numba.core.caching import NullCache

from mabgrasp.bandits import BernoulliArms, registry
from mabgrasp.bandits.fused_form import FusedForm, FusedPolicy
from mabgrasp.bandits.policies import Policy
from mabgrasp.planar.sampler import OutcomeTable
from mabgrasp.planning import fused
from mabgrasp.planning.planner import Planner, build_stopping
from mabgrasp.rng import generator_key, hash_counter, to_unit


# -- the policy: greedy on the posterior means, ties broken at random ----------
class GreedyState(NamedTuple):
    """Scratch for the tied arms."""

    ties: np.ndarray


@numba.njit
def greedy_start(state, key, alpha, beta):
    return key


@numba.njit
def greedy_decide(state, seed, n, alpha, beta):
    best, m = -1.0, 0
    for i in range(alpha.shape[0]):
        v = alpha[i] / (alpha[i] + beta[i])
        if v > best:
            best, m = v, 0
        if v == best:
            state.ties[m] = i
            m += 1
    u = to_unit(hash_counter(seed, 0, n, 0, 0))
    return state.ties[min(int(u * m), m - 1)], n + 1


@numba.njit
def greedy_update(state, arm, r, alpha, beta):
    pass  # the posterior is all it learns from


@numba.njit
def _select(state, key, alpha, beta, k):
    seed = greedy_start(state, key, alpha, beta)
    out = np.empty(k, np.int64)
    n = np.int64(0)
    for d in range(k):
        out[d], n = greedy_decide(state, seed, n, alpha, beta)
    return out


class GreedyTies(FusedPolicy):
    name = "greedy-ties"
    fused_form = FusedForm(GreedyState, greedy_start, greedy_decide, greedy_update)

    def prepare(self, context):
        super().prepare(context)
        self.ties = np.zeros(self.n_arms, np.int64)

    def fused_state(self, posterior):
        return GreedyState(self.ties)

    def select(self, posterior, rng, k=1):
        return _select(self.fused_state(posterior), generator_key(rng), posterior.alpha,
                       posterior.beta, k)


@pytest.fixture
def greedy(monkeypatch):
    # The registry line.
    monkeypatch.setitem(registry._POLICIES, "greedy-ties", (__name__, "GreedyTies"))
    # The loops' disk cache would name this test's class in its index, which
    # other processes could not load: compile them in memory here.
    for loop in (fused.run_cached, fused.run_live):
        monkeypatch.setattr(loop, "_cache", NullCache())
    return "greedy-ties"


def _runs(source, policy, budget, seed=4):
    runs = []
    for use_fused in (True, False):
        p = Planner(source, policy, build_stopping(budget), seed=seed, check_every=1,
                    fused=use_fused)
        res = p.run()
        runs.append((p._fused, p.counts.copy(), p.posterior.alpha.copy(), res.trace["best"],
                     res.best_arm))
    return runs


def test_a_policy_defined_outside_runs_fused_and_matches_its_python_path(greedy):
    means = np.random.default_rng(2).beta(2, 4, size=60)
    (mode_f, *fused_run), (mode_p, *python_run) = _runs(BernoulliArms(means, seed=3), greedy,
                                                         600)
    assert isinstance(registry.make_policy(greedy), FusedPolicy)
    assert (mode_f, mode_p) == ("cached", None)
    for a, b in zip(fused_run, python_run, strict=True):
        np.testing.assert_array_equal(a, b)
    # It explored: ties at the start were broken over many arms.
    assert np.count_nonzero(fused_run[0]) > 10


def test_it_runs_on_the_live_loop_too(greedy, fish_problem):
    (mode_f, *fused_run), (_, *python_run) = _runs(fish_problem.sampler(0), greedy, 300)
    assert mode_f == "live"
    for a, b in zip(fused_run, python_run, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_table_source_takes_the_cached_loop(greedy):
    rng = np.random.default_rng(1)
    table = OutcomeTable(rng.random((20, 40)) < rng.random(20)[:, None])
    (mode_f, *fused_run), (_, *python_run) = _runs(table, greedy, 400)
    assert mode_f == "cached"
    for a, b in zip(fused_run, python_run, strict=True):
        np.testing.assert_array_equal(a, b)


def test_plain_policies_and_missing_forms_are_not_fused():
    assert not isinstance(registry.make_policy("gittins"), FusedPolicy)
    assert isinstance(registry.make_policy("thompson-corr"), FusedPolicy)

    class NoState(FusedPolicy):
        name = "no-state"

    with pytest.raises(TypeError):
        NoState()
    assert issubclass(GreedyTies, Policy)
