"""Exact checks of the schedule and index policies' decision laws
(``mabgrasp/bandits/policies.py``), written against the mutants that survived
the mutation driver (issue 26, item 5).

Each schedule is checked against its definition worked out here on small
cases: which arms pruning drops and when, sequential halving's rounds, queue
and survivors, the Gittins policy's top-k of a stand-in index table.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import (
    GittinsIndexPolicy,
    IterativePruning,
    Policy,
    SequentialHalving,
    UniformAllocation,
)
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.errors import ConfigError


def _named(word: str) -> str:
    """A pattern matching ``word`` as a whole word (not inside ``XXwordXX``)."""
    return rf"(?<![A-Za-z]){word}(?![A-Za-z])"


def _post_with_means(means, n=100):
    """A posterior whose sample means are ``means`` (``n`` pulls an arm)."""
    m = np.asarray(means, float)
    s = np.round(m * n)
    return BetaPosterior.from_arrays(1.0 + s, 1.0 + n - s)


def test_base_policy_defaults_and_state_round_trip():
    p = Policy()
    p.prepare(PolicyContext(4, 50, seed=3))
    assert (p.n_arms, p.budget, p.context.seed) == (4, 50, 3)
    p.reset(7, 9, seed=5)
    assert (p.n_arms, p.budget, p.context.seed) == (7, 9, 5)
    post = BetaPosterior(3)
    assert p.max_batch(post) == 1
    with pytest.raises(NotImplementedError):
        p.select(post, np.random.default_rng(0))
    assert p.observe(np.array([0]), np.array([1.0]), post) is None
    assert repr(p) == "Policy()" and repr(UniformAllocation()) == "UniformAllocation()"
    # recommend is the posterior's best (highest mean).
    post = BetaPosterior.from_arrays(np.array([1.0, 5.0, 2.0]), np.array([1.0, 1.0, 1.0]))
    assert p.recommend(post, np.random.default_rng(0)) == 1


def test_state_dict_copies_and_load_checks_names():
    pol = IterativePruning(period=10)
    pol.reset(5, 100)
    st = pol.state_dict()
    assert set(st) == {"alive", "_since", "_rng_state"}
    pol.alive[2] = False
    assert st["alive"][2], "state_dict holds a copy"
    pol.load_state_dict(st)
    assert pol.alive[2]
    st["alive"][0] = False
    assert pol.alive[0], "load_state_dict stores a copy"
    bad = dict(st)
    del bad["_since"]
    bad["extra"] = 1
    with pytest.raises(
        ConfigError, match=r"pruning state: missing \['_since'\], unexpected \['extra'\]"
    ):
        pol.load_state_dict(bad)
    with pytest.raises(ConfigError, match=r"missing \[\], unexpected \['x'\]"):
        pol.load_state_dict({**st, "x": 0})


def test_uniform_allocation_is_uniform_and_unbounded():
    pol = UniformAllocation()
    pol.reset(6)
    post = BetaPosterior(6)
    assert pol.max_batch(post) == 1 << 62
    arms = pol.select(post, np.random.default_rng(0), 60_000)
    assert arms.dtype == np.int64 and arms.shape == (60_000,)
    counts = np.bincount(arms, minlength=6)
    assert counts.size == 6 and counts.min() > 0
    # Chi-square with 5 dof: 20.5 is its 0.999 quantile.
    assert ((counts - 10_000) ** 2 / 10_000).sum() < 20.5
    assert pol.select(post, np.random.default_rng(0)).shape == (1,)
    with pytest.raises(ConfigError, match=_named("k")):
        pol.select(post, np.random.default_rng(0), 0)


@pytest.mark.parametrize("period,fraction", [(0, 0.1), (10, 0.0), (10, 1.0), (10, -0.2)])
def test_pruning_rejects_bad_parameters(period, fraction):
    with pytest.raises(ConfigError, match=_named("period" if period < 1 else "fraction")):
        IterativePruning(period, fraction)


def test_pruning_parameters_kept():
    pol = IterativePruning(7, 0.25)
    assert pol.period == 7 and pol.fraction == 0.25 and type(pol.fraction) is float
    assert IterativePruning().period == 1000 and IterativePruning().fraction == 0.1
    IterativePruning(1, 1e-9)


def test_pruning_drops_the_lowest_sample_means_on_schedule():
    means = [0.5, 0.1, 0.9, 0.3, 0.7, 0.2, 0.8, 0.6, 0.4, 0.05]
    post = _post_with_means(means)
    pol = IterativePruning(period=5, fraction=0.3)
    pol.reset(10, 1000)
    rng = np.random.default_rng(1)
    assert pol.max_batch(post) == 5
    pol.observe(np.array([0, 1, 2]), np.zeros(3), post)
    assert pol.alive.all() and pol.max_batch(post) == 2
    pol.observe(np.array([0]), np.zeros(1), post)
    assert pol.alive.all() and pol.max_batch(post) == 1
    pol.observe(np.array([0]), np.zeros(1), post)  # 5 pulls: prune ceil(0.3 * 10) = 3
    assert sorted(np.flatnonzero(~pol.alive)) == [1, 5, 9]
    assert pol.max_batch(post) == 5
    # Only survivors are selected.
    assert set(pol.select(post, rng, 2000).tolist()) == set(np.flatnonzero(pol.alive))
    pol.observe(np.arange(6), np.zeros(6), post)  # past the period: ceil(0.3 * 7) = 3 more
    assert sorted(np.flatnonzero(~pol.alive)) == [0, 1, 3, 5, 8, 9]
    assert pol._since == 0


def test_pruning_keeps_at_least_one_arm():
    post = _post_with_means([0.2, 0.9, 0.4])
    pol = IterativePruning(period=1, fraction=0.9)
    pol.reset(3, 100)
    pol.observe(np.array([0]), np.zeros(1), post)  # ceil(2.7) = 3 capped at 2
    assert np.flatnonzero(pol.alive).tolist() == [1]
    pol.observe(np.array([1]), np.zeros(1), post)
    assert np.flatnonzero(pol.alive).tolist() == [1]


def test_pruning_recommends_among_survivors_only():
    post = _post_with_means([0.2, 0.9, 0.4, 0.6])
    pol = IterativePruning(period=1, fraction=0.5)
    pol.reset(4, 100)
    pol.alive[:] = [True, False, True, True]
    assert pol.recommend(post, np.random.default_rng(0)) == 3


def test_pruning_ties_are_broken_by_its_own_stream():
    """Equal means: which arm goes depends on the context seed, not on select's rng."""
    post = BetaPosterior(8)
    dropped = set()
    for seed in range(12):
        pol = IterativePruning(period=1, fraction=0.2)
        pol.reset(8, 100, seed=seed)
        pol.observe(np.array([0]), np.zeros(1), post)
        gone = tuple(np.flatnonzero(~pol.alive))
        assert len(gone) == 2
        again = IterativePruning(period=1, fraction=0.2)
        again.reset(8, 100, seed=seed)
        again.observe(np.array([0]), np.zeros(1), post)
        assert tuple(np.flatnonzero(~again.alive)) == gone
        dropped.add(gone)
    assert len(dropped) > 3


@pytest.mark.parametrize("k,rounds", [(1, 1), (2, 1), (3, 2), (4, 2), (5, 3), (16, 4), (17, 5)])
def test_halving_round_count(k, rounds):
    pol = SequentialHalving()
    pol.reset(k, 1000)
    assert pol.rounds == rounds == max(1, math.ceil(math.log2(max(k, 2))))


def test_halving_needs_a_budget():
    with pytest.raises(
        ConfigError, match=r"^sequential halving needs a pull budget \(max_pulls\)$"
    ):
        SequentialHalving().reset(4, None)
    pol = SequentialHalving()
    pol.reset(4, 10)
    assert pol.alive.dtype == np.bool_, "checkpoints carry a bool mask"
    pol = IterativePruning()
    pol.reset(4, 10)
    assert pol.alive.dtype == np.bool_


def test_halving_schedule_on_a_small_case():
    """K = 5, T = 60: 3 rounds; round 1 pulls each arm 60 // 15 = 4 times (the
    arms in order, four times over), keeps ceil(5/2) = 3 by sample mean; round 2
    60 // 9 = 6 each of 3, keeps 2; round 3 10 each, keeps 1; then the survivor."""
    means = [0.3, 0.8, 0.1, 0.6, 0.5]
    post = _post_with_means(means)
    pol = SequentialHalving()
    pol.reset(5, 60)
    rng = np.random.default_rng(0)
    assert pol.max_batch(post) == 20
    first = pol.select(post, rng, 7)
    assert first.tolist() == [0, 1, 2, 3, 4, 0, 1] and first.dtype == np.int64
    pol.observe(first, np.zeros(7), post)
    assert pol.max_batch(post) == 13 and pol.alive.all()
    rest = pol.select(post, rng, 13)
    assert rest.tolist() == [2, 3, 4] + [0, 1, 2, 3, 4] * 2
    pol.observe(rest, np.zeros(13), post)
    assert np.flatnonzero(pol.alive).tolist() == [1, 3, 4] and pol._round == 1
    assert pol.max_batch(post) == 18
    r2 = pol.select(post, rng, 18)
    assert r2.tolist() == [1, 3, 4] * 6
    pol.observe(r2, np.zeros(18), post)
    assert np.flatnonzero(pol.alive).tolist() == [1, 3] and pol.max_batch(post) == 20
    r3 = pol.select(post, rng, 20)
    pol.observe(r3, np.zeros(20), post)
    assert np.flatnonzero(pol.alive).tolist() == [1] and pol._round == 3
    # After the last round: the survivor, round after round, and no more rounds.
    assert pol.max_batch(post) == 20
    tail = pol.select(post, rng, 25)
    assert tail.tolist() == [1] * 25
    pol.observe(tail, np.zeros(25), post)
    assert pol._round == 3 and np.flatnonzero(pol.alive).tolist() == [1]
    assert pol.recommend(post, rng) == 1


def test_halving_pads_a_short_queue_and_recommends_survivors():
    post = _post_with_means([0.9, 0.2, 0.4, 0.3])
    pol = SequentialHalving()
    pol.reset(4, 8)  # 2 rounds: 8 // (4 * 2) = 1 pull each
    assert pol.select(post, np.random.default_rng(0), 6).tolist() == [0, 1, 2, 3, 3, 3]
    assert pol.max_batch(post) == 1, "at least one"
    pol.reset(4, 4)  # 4 // 8 = 0, at least once
    assert pol._queue.tolist() == [0, 1, 2, 3]
    pol.alive[:] = [False, True, True, False]
    pol._queue, pol._pos = pol._queue[:0], 0
    assert pol.select(post, np.random.default_rng(0), 3).tolist() == [1, 1, 1]
    assert pol.recommend(post, np.random.default_rng(0)) == 2


def test_halving_keeps_survivors_until_the_queue_is_done():
    post = _post_with_means([0.9, 0.2, 0.4, 0.3])
    pol = SequentialHalving()
    pol.reset(4, 16)
    pol.observe(pol.select(post, np.random.default_rng(0), 7), np.zeros(7), post)
    assert pol.alive.all()
    pol.observe(pol.select(post, np.random.default_rng(0), 1), np.zeros(1), post)
    assert np.flatnonzero(pol.alive).tolist() == [0, 2]


class _Table:
    """A stand-in Gittins table: index = alpha / (alpha + beta) + 0.01 beta (any
    function of the state will do); counts its lookups."""

    def __init__(self):
        self.calls = {"index": 0, "index_one": 0}

    def index(self, a, b):
        self.calls["index"] += 1
        return np.asarray(a) / (np.asarray(a) + np.asarray(b)) + 0.01 * np.asarray(b)

    def index_one(self, a, b):
        self.calls["index_one"] += 1
        return a / (a + b) + 0.01 * b


def test_gittins_policy_pulls_the_highest_indices_and_refreshes_pulled_arms():
    with pytest.raises(ConfigError, match=_named("gamma")):
        GittinsIndexPolicy(1.0)
    with pytest.raises(ConfigError, match=_named("gamma")):
        GittinsIndexPolicy(0.0)
    tab = _Table()
    pol = GittinsIndexPolicy(0.9, table=tab)
    assert pol.gamma == 0.9 and GittinsIndexPolicy(table=tab).gamma == 0.98
    pol.reset(5, 100)
    post = BetaPosterior.from_arrays(
        np.array([2.0, 5.0, 1.0, 3.0, 4.0]), np.array([2.0, 1.0, 1.0, 3.0, 1.0])
    )
    rng = np.random.default_rng(0)
    pol.observe(np.array([0]), np.array([1.0]), post)  # no index yet: nothing to refresh
    assert tab.calls == {"index": 0, "index_one": 0}
    ref = tab.index(post.alpha, post.beta)
    tab.calls["index"] = 0
    assert pol.select(post, rng).tolist() == [int(np.argmax(ref))]
    assert sorted(pol.select(post, rng, 3).tolist()) == sorted(np.argsort(-ref)[:3].tolist())
    assert tab.calls["index"] == 1, "built once, then kept"
    # One pull: arm 1 (the leader) fails twice.
    post.update(np.array([1]), np.array([0.0]))
    pol.observe(np.array([1]), np.array([0.0]), post)
    post.update(np.array([1]), np.array([0.0]))
    pol.observe(np.array([1]), np.array([0.0]), post)
    assert tab.calls["index_one"] == 2
    np.testing.assert_allclose(pol._index, tab.index(post.alpha, post.beta), rtol=1e-15)
    # A batch: the pulled arms (repeats included) are looked up together.
    arms = np.array([4, 4, 2])
    post.update(arms, np.array([0.0, 0.0, 1.0]))
    pol.observe(arms, np.array([0.0, 0.0, 1.0]), post)
    np.testing.assert_allclose(pol._index, tab.index(post.alpha, post.beta), rtol=1e-15)
    ref = tab.index(post.alpha, post.beta)
    assert pol.select(post, rng).tolist() == [int(np.argmax(ref))]
    # A new run starts without the old index.
    pol.reset(5, 100)
    assert pol._index is None and pol.table is tab


def test_names_config_defaults_and_state_keys():
    """What the registry, the front ends and checkpoints read off the classes."""
    from mabgrasp.bandits.registry import make_policy

    assert [
        c.name for c in (UniformAllocation, IterativePruning, SequentialHalving, GittinsIndexPolicy)
    ] == ["uniform", "pruning", "halving", "gittins"]
    assert type(make_policy("uniform")) is UniformAllocation
    assert type(make_policy("pruning")) is IterativePruning
    assert type(make_policy("halving")) is SequentialHalving
    assert IterativePruning.config_defaults == (
        ("period", "experiment.prune_period"),
        ("fraction", "experiment.prune_fraction"),
    )
    assert Policy.config_defaults == () and GittinsIndexPolicy.config_defaults == ()
    assert GittinsIndexPolicy.state_keys == () and Policy.state_keys == ()
    p = Policy()
    p.reset(3)
    assert p.state_dict() == {}
    p.load_state_dict({})


def test_halving_resumes_from_its_state_mid_round():
    post = _post_with_means([0.9, 0.2, 0.4, 0.3, 0.8, 0.1])
    a = SequentialHalving()
    a.reset(6, 90, seed=4)
    a.observe(a.select(post, np.random.default_rng(0), 20), np.zeros(20), post)
    st = a.state_dict()
    assert set(st) == {"alive", "_round", "_queue", "_pos", "_rng_state"}
    b = SequentialHalving()
    b.reset(6, 90, seed=4)
    b.load_state_dict(st)
    for _ in range(6):
        x, y = a.select(post, None, 7), b.select(post, None, 7)
        np.testing.assert_array_equal(x, y)
        a.observe(x, np.zeros(7), post)
        b.observe(y, np.zeros(7), post)
        np.testing.assert_array_equal(a.alive, b.alive)
    assert a._round == b._round >= 1


def test_single_draw_by_default_and_a_drop_of_one():
    post = _post_with_means([0.5, 0.1, 0.9, 0.3, 0.7])
    rng = np.random.default_rng(0)
    for pol in (IterativePruning(period=1, fraction=0.1), SequentialHalving(), UniformAllocation()):
        pol.reset(5, 100)
        assert pol.select(post, rng).shape == (1,)
    pol = IterativePruning(period=1, fraction=0.1)
    pol.reset(5, 100)
    pol.observe(np.array([0]), np.zeros(1), post)  # ceil(0.5) = 1
    assert np.flatnonzero(~pol.alive).tolist() == [1]
