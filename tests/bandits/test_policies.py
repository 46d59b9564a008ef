import numpy as np
import pytest
from scipy import stats

from mabgrasp.bandits import (
    POLICY_NAMES,
    BernoulliArms,
    BetaPosterior,
    IterativePruning,
    SequentialHalving,
    make_policy,
)
from mabgrasp.bandits._draws import beta_samples
from mabgrasp.errors import ConfigError
from mabgrasp.planning.planner import Planner, build_stopping


@pytest.mark.parametrize(
    "a,b", [(1, 1), (1, 6), (4, 2), (3, 9), (1, 40), (25, 4), (60, 80), (0.5, 2.5)]
)
def test_fast_beta_draws_have_the_beta_law(a, b):
    n = 20_000
    x = beta_samples(np.uint64(a * 1000 + b), np.full(n, float(a)), np.full(n, float(b)),
                     np.ones(n, bool))
    # KS test at a fixed seed; p > 1e-3 means the law matches.
    assert stats.kstest(x, stats.beta(a, b).cdf).pvalue > 1e-3


def _gap_arms():
    means = np.full(40, 0.3)
    means[17] = 0.75
    means[3] = 0.5
    return BernoulliArms(means, seed=5)


#: Allocation-blind policies: uniform allocation, and pruning, whose three
#: prunings in 4,000 pulls (every 1,000, a tenth) leave arm 17's share at 0.035
#: against uniform's 0.025 (its schedule: test_pruning_drops_a_tenth_each_period).
_BLIND = ("uniform", "pruning")


@pytest.mark.parametrize("name", [p for p in POLICY_NAMES if p != "gittins"])
def test_every_policy_finds_a_clear_best_arm(name):
    """Finding arm 17 is not enough: uniform allocation finds it too (issue 26,
    item 8). An adaptive policy must also spend at least 0.1 of its pulls on
    it: uniform's share is 1/40 = 0.025 with sd 0.0025 (binomial, 4,000
    pulls), so 0.1 is 30 sd above it; measured 0.14 (ucb) to 0.90. Checked by
    aliasing each adaptive name to UniformAllocation in the registry: all
    fail."""
    arms = _gap_arms()
    planner = Planner(arms, make_policy(name), build_stopping(4000), seed=1)
    res = planner.run()
    assert res.best_arm == 17, name
    assert res.pulls == 4000
    assert abs(res.p_f - 0.75) < 0.15
    share = planner.posterior.pulls[17] / planner.posterior.total_pulls
    if name == "uniform":
        assert abs(share - 1 / 40) < 4 * np.sqrt(1 / 40 * 39 / 40 / 4000)
    elif name not in _BLIND:
        assert share >= 0.1, (name, share)


def test_thompson_concentrates_pulls_on_the_best_arm():
    res = Planner(_gap_arms(), "thompson", build_stopping(4000), seed=2)
    res.run()
    share = res.posterior.pulls[17] / res.posterior.total_pulls
    assert share > 0.6


def test_pruning_drops_a_tenth_each_period():
    pol = IterativePruning(period=100, fraction=0.1)
    p = Planner(BernoulliArms(np.linspace(0.1, 0.9, 50), seed=0), pol, build_stopping(300),
                seed=0)
    p.run()
    # ceil(10%) dropped each time: 50 -> 45 -> 40 -> 36 survivors.
    assert pol.alive.sum() == 36
    assert pol.alive[-1]


def test_sequential_halving_halves_survivors():
    pol = SequentialHalving()
    means = np.linspace(0.05, 0.95, 16)
    p = Planner(BernoulliArms(means, seed=0), pol, build_stopping(3200), seed=0)
    r = p.run()
    assert pol.alive.sum() == 1 and r.best_arm == 15
    with pytest.raises(ConfigError, match="budget"):
        SequentialHalving().reset(10, None)


def test_batch_thompson_returns_k_arms():
    post = BetaPosterior(100)
    pol = make_policy("thompson")
    pol.reset(100)
    arms = pol.select(post, np.random.default_rng(0), 8)
    assert arms.shape == (8,) and arms.dtype == np.int64
    assert len(set(arms.tolist())) > 4


def test_policy_errors_name_their_parameter():
    with pytest.raises(ConfigError, match="unknown policy"):
        make_policy("softmax")
    with pytest.raises(ConfigError, match="gamma"):
        make_policy("gittins", gamma=1.0)
    with pytest.raises(ConfigError, match="period"):
        IterativePruning(period=0)
    with pytest.raises(ConfigError, match="beta"):
        make_policy("ttts", beta=0)
    with pytest.raises(ConfigError, match="k"):
        make_policy("thompson").select(BetaPosterior(3), np.random.default_rng(0), 0)


def test_gittins_policy_finds_the_best_arm_with_a_small_table():
    from mabgrasp.bandits.gittins import build_table

    table = build_table(0.98, 200)
    pol = make_policy("gittins", gamma=0.98, table=table)
    res = Planner(_gap_arms(), pol, build_stopping(3000), seed=0).run()
    assert res.best_arm == 17
    # Batch (Gittins top-M): the M highest indices, distinct.
    post = BetaPosterior(40)
    pol.reset(40, 100)
    arms = pol.select(post, np.random.default_rng(0), 5)
    assert len(set(arms.tolist())) == 5
