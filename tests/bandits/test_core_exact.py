"""Exact checks of the stopping rules and the posterior, written against the
mutants that survived ``mutmut`` (issue 26, item 5): boundaries (strict or
not), reasons, composition, and agreement with SciPy's Beta quantiles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.stopping import (
    AnyOf,
    Budget,
    IntervalWidth,
    Separation,
    StoppingRule,
    _max_upper,
)
from mabgrasp.errors import ConfigError


def _post(alpha, beta) -> BetaPosterior:
    return BetaPosterior.from_arrays(np.asarray(alpha, float), np.asarray(beta, float))


# -- stopping rules ----------------------------------------------------------
@pytest.mark.parametrize("rule", [IntervalWidth, Separation])
@pytest.mark.parametrize("eps,level", [(0.0, 0.95), (1.0, 0.95), (-0.1, 0.95), (0.1, 0.0),
                                       (0.1, 1.0), (0.1, 1.5)])
def test_width_and_level_must_be_inside_the_unit_interval(rule, eps, level):
    with pytest.raises(ConfigError, match="epsilon" if eps <= 0 or eps >= 1 else "level"):
        rule(eps, level)


@pytest.mark.parametrize("rule", [IntervalWidth, Separation])
def test_width_and_level_just_inside_are_accepted(rule):
    rule(1e-9, 1e-9)
    rule(1 - 1e-9, 1 - 1e-9)


def test_budget_stops_at_exactly_its_pulls():
    p = BetaPosterior(3)
    b = Budget(10)
    assert not b.should_stop(p, 0, 9)
    assert b.should_stop(p, 0, 10) and b.should_stop(p, 0, 11)
    assert b.reason() == "budget" and b.which(p, 0, 10) == "budget" and b.which(p, 0, 9) is None
    with pytest.raises(ConfigError, match=r"(?<![A-Za-z])max_pulls(?![A-Za-z])"):
        Budget(0)
    assert type(Budget(np.int64(7)).max_pulls) is int
    assert Budget(1).max_pulls == 1


def test_interval_width_is_strict_and_uses_its_level():
    p = _post([30.0, 2.0], [10.0, 2.0])
    lo, hi = p.interval(0, 0.9)
    w = hi - lo
    lo95, hi95 = stats.beta(30, 10).ppf([0.025, 0.975])
    assert IntervalWidth(0.5).should_stop(p, 0, 0) == bool(hi95 - lo95 < 0.5)
    assert not IntervalWidth(w, 0.9).should_stop(p, 0, 0), "width == epsilon must not stop"
    assert IntervalWidth(w * (1 + 1e-9), 0.9).should_stop(p, 0, 0)
    assert not IntervalWidth(w * (1 - 1e-9), 0.9).should_stop(p, 0, 0)
    assert IntervalWidth(0.1).reason() == "interval"
    assert IntervalWidth(0.99).which(p, 0, 0) == "interval"
    assert IntervalWidth(1e-6).which(p, 0, 0) is None
    # The default level is 0.95: its interval, not the 0.9 one.
    w95 = hi95 - lo95
    assert IntervalWidth(w95 * (1 + 1e-7)).should_stop(p, 0, 0)
    assert not IntervalWidth(w95 * (1 - 1e-7)).should_stop(p, 0, 0)
    assert IntervalWidth(0.1).level == 0.95 and Separation(0.1).level == 0.95


def test_max_upper_is_the_largest_other_quantile():
    rng = np.random.default_rng(4)
    for _ in range(40):
        k = int(rng.integers(2, 30))
        a = rng.integers(1, 60, k).astype(float)
        b = rng.integers(1, 60, k).astype(float)
        skip = int(rng.integers(0, k))
        tail = float(rng.choice([0.025, 0.05, 0.2]))
        q = stats.beta(a, b).ppf(1 - tail)
        q[skip] = -np.inf
        assert _max_upper(a, b, skip, tail) == pytest.approx(q.max(), abs=1e-9)


def test_separation_boundary_tail_and_single_arm():
    p = _post([80.0, 20.0, 20.0], [20.0, 80.0, 60.0])
    lo, _ = p.interval(0, 0.9)
    up = max(stats.beta(a, b).ppf(0.95) for a, b in ((20, 80), (20, 60)))
    assert lo - up > 0, "arm 0 is separated at level 0.9"
    assert Separation(1e-6, 0.9).should_stop(p, 0, 0)
    assert not Separation(1e-6, 0.9).should_stop(p, 1, 0)
    q = _post([60.0, 50.0], [40.0, 50.0])
    lo, _ = q.interval(0, 0.9)
    up = stats.beta(50, 50).ppf(0.95)
    need = up - lo  # > 0: not separated, stop once epsilon exceeds it
    assert need > 0
    assert not Separation(need * (1 - 1e-6), 0.9).should_stop(q, 0, 0)
    assert Separation(need * (1 + 1e-6), 0.9).should_stop(q, 0, 0)
    assert Separation(0.01).should_stop(BetaPosterior(1), 0, 0)
    assert Separation(0.01).reason() == "separation"
    assert Separation(1e-6, 0.9).which(p, 0, 0) == "separation"
    assert Separation(1e-6, 0.9).which(p, 1, 0) is None
    # The default level is 0.95 (tail 0.025), not 0.9.
    lo95, _ = q.interval(0, 0.95)
    need95 = stats.beta(50, 50).ppf(0.975) - lo95
    assert not Separation(need95 * (1 - 1e-6)).should_stop(q, 0, 0)
    assert Separation(need95 * (1 + 1e-6)).should_stop(q, 0, 0)


def test_any_of_composes_and_names_the_first_rule_that_fires():
    p = _post([30.0, 2.0], [10.0, 2.0])
    rule = Budget(5) | IntervalWidth(0.99) | Separation(0.99)
    assert isinstance(rule, AnyOf) and len(rule.rules) == 3
    assert rule.which(p, 0, 5) == "budget"
    assert rule.which(p, 0, 1) == "interval"
    assert (Budget(5) | IntervalWidth(1e-6)).which(p, 0, 1) is None
    assert not (Budget(5) | IntervalWidth(1e-6)).should_stop(p, 0, 1)
    assert (Budget(5) | IntervalWidth(1e-6)).should_stop(p, 0, 6)
    assert (IntervalWidth(1e-6) | Budget(5)).which(p, 0, 6) == "budget"

    class Never(StoppingRule):
        def should_stop(self, posterior, best, pulls):
            return False

    assert Never().reason() == "Never" and Never().which(p, 0, 0) is None
    with pytest.raises(NotImplementedError):
        StoppingRule().should_stop(p, 0, 0)


# -- the posterior -----------------------------------------------------------
def test_posterior_prior_and_counts():
    p = BetaPosterior(3, alpha0=2.0, beta0=0.5)
    np.testing.assert_array_equal(p.alpha, [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(p.beta, [0.5, 0.5, 0.5])
    p.update(np.array([1]), np.array([1.0]))
    p.update(np.array([1, 2, 2]), np.array([0.0, 1.0, 0.0]))
    np.testing.assert_array_equal(p.alpha, [2.0, 3.0, 3.0])
    np.testing.assert_array_equal(p.beta, [0.5, 1.5, 1.5])
    np.testing.assert_array_equal(p.pulls, [0.0, 2.0, 2.0])
    assert p.total_pulls == 4 and p.n_arms == 3
    np.testing.assert_allclose(p.mean(), [0.8, 2 / 3, 2 / 3])
    assert p.mean(1) == pytest.approx(3 / 4.5)
    np.testing.assert_allclose(p.sample_mean(), [0.5, 0.5, 0.5])
    p.update(np.array([0]), np.array([1.0]))
    assert p.sample_mean(0) == 1.0
    c = p.copy()
    c.update(np.array([0]), np.array([0.0]))
    assert p.alpha[0] == 3.0 and p.beta[0] == 0.5 and c.beta[0] == 1.5
    assert (c.alpha0, c.beta0) == (2.0, 0.5)


@pytest.mark.parametrize("arms,rewards", [([3], [1.0]), ([-1], [0.0]), ([0, 3], [1, 0]),
                                          ([0, -1], [1, 0]), ([0, 1], [1])])
def test_posterior_rejects_bad_updates(arms, rewards):
    with pytest.raises(ConfigError):
        BetaPosterior(3).update(np.array(arms), np.array(rewards, float))


def test_posterior_checks_its_construction():
    for bad in ((0,), (3, 0.0), (3, 1.0, -1.0)):
        with pytest.raises(ConfigError):
            BetaPosterior(*bad)
    with pytest.raises(ConfigError):
        BetaPosterior.from_arrays(np.ones(3), np.ones(2))
    with pytest.raises(ConfigError):
        BetaPosterior.from_arrays(np.ones((2, 2)), np.ones((2, 2)))
    p = BetaPosterior.from_arrays(np.array([2.0, 3.0]), np.array([4.0, 5.0]), 0.5, 0.25)
    assert (p.alpha0, p.beta0) == (0.5, 0.25)
    np.testing.assert_array_equal(p.pulls, [5.25, 7.25])


def test_interval_is_scipys_equal_tailed_interval():
    p = _post([3.0, 40.0, 1.0], [7.0, 2.0, 1.0])
    for level in (0.5, 0.9, 0.95):
        lo, hi = p.interval(None, level)
        t = 0.5 * (1 - level)
        np.testing.assert_allclose(lo, stats.beta([3, 40, 1], [7, 2, 1]).ppf(t), atol=1e-9)
        np.testing.assert_allclose(hi, stats.beta([3, 40, 1], [7, 2, 1]).ppf(1 - t), atol=1e-9)
        one = p.interval(1, level)
        assert isinstance(one[0], float) and one == pytest.approx((lo[1], hi[1]))
    assert p.interval(0) == pytest.approx(tuple(stats.beta(3, 7).ppf([0.025, 0.975])))
    for bad in (0.0, 1.0):
        with pytest.raises(ConfigError):
            p.interval(0, bad)


def test_argmax_random_tie_is_uniform_over_ties_and_exact_otherwise():
    rng = np.random.default_rng(0)
    v = np.array([0.1, 0.9, 0.3, 0.9, 0.9, -np.inf])
    picks = np.array([argmax_random_tie(v, rng)[0] for _ in range(3000)])
    assert set(picks) == {1, 3, 4}
    # Each of the three ties 1000 +- 4 sd (binomial sd 25.8).
    assert all(abs(np.sum(picks == i) - 1000) < 4 * 25.8 for i in (1, 3, 4))
    assert argmax_random_tie(np.array([0.2, 0.7, 0.1]), rng)[0] == 1
    assert argmax_random_tie(np.array([np.nan, 0.5, np.nan]), rng)[0] == 1
    assert argmax_random_tie(np.array([np.nan, np.nan]), rng)[0] in (0, 1)
    top = argmax_random_tie(np.array([0.5, 0.1, 0.9, 0.7]), rng, 3)
    assert top.tolist() == [2, 3, 0] and top.dtype == np.int64
    assert sorted(argmax_random_tie(np.array([0.5, 0.1]), rng, 2).tolist()) == [0, 1]
    for k in (0, 5):
        with pytest.raises(ConfigError):
            argmax_random_tie(np.array([0.5, 0.1, 0.9, 0.7]), rng, k)
    best = [BetaPosterior(4).best(rng) for _ in range(400)]
    assert set(best) == {0, 1, 2, 3}, "a fixed tie order would favour arm 0"


def test_argmax_random_tie_edge_cases():
    """Survivors of mutmut on posterior.py: the default k, a maximum at index 0,
    no draw spent on a unique maximum, and the top-k set for every k."""
    rng = np.random.default_rng(1)
    assert argmax_random_tie(np.array([0.9, 0.1, 0.2]), rng).shape == (1,)
    # A unique maximum at index 0 is always chosen (not read as "all NaN").
    assert {int(argmax_random_tie(np.array([0.9, 0.1, 0.2, 0.1]), rng)[0])
            for _ in range(200)} == {0}
    # A unique maximum spends no random draw: the stream (the pinned digests) depends on it.
    a, b = np.random.default_rng(7), np.random.default_rng(7)
    argmax_random_tie(np.array([0.1, 0.9, 0.3]), a)
    assert a.integers(0, 1 << 30) == b.integers(0, 1 << 30)
    for _ in range(50):
        n = int(rng.integers(2, 40))
        v = rng.permutation(n).astype(float)  # distinct values
        for k in range(1, n + 1):
            top = argmax_random_tie(v, rng, k)
            assert top.tolist() == np.argsort(-v)[:k].tolist(), (n, k)


def test_posterior_names_its_bad_parameter_and_keeps_defaults():
    word = r"(?<![A-Za-z]){}(?![A-Za-z0-9])"
    for args, name in (((0,), "n_arms"), ((3, 0.0), "alpha0"), ((3, 1.0, 0.0), "beta0")):
        with pytest.raises(ConfigError, match=word.format(name)):
            BetaPosterior(*args)
    p = BetaPosterior.from_arrays(np.array([3.0, 1.0]), np.array([1.0, 4.0]))
    assert (p.alpha0, p.beta0) == (1.0, 1.0)
    np.testing.assert_array_equal(p.pulls, [2.0, 3.0])
    with pytest.raises(ConfigError, match="same length"):
        BetaPosterior(3).update(np.array([0]), np.array([1.0, 0.0]))
    with pytest.raises(ConfigError, match=r"\[0, 3\)"):
        BetaPosterior(3).update(np.array([3]), np.array([1.0]))
    with pytest.raises(ConfigError, match="one shape"):
        BetaPosterior.from_arrays(np.ones(3), np.ones(2))


def test_max_upper_prunes_with_cantellis_bound(monkeypatch):
    """Cantelli's bound is what keeps the separation rule cheap: over 1,000 arms
    (50-400 pulls each, means ~ Beta(2, 5)) only the arms whose bound can
    still beat the running maximum get an exact quantile (measured: 35 of 999
    at tail 0.025). A looser bound or a loop that does not stop early gives
    the same answer at many more quantiles; 70 (twice the measured) fails them."""
    import mabgrasp.bandits.stopping as stopping

    calls = []
    exact = stopping.upper_quantile
    monkeypatch.setattr(stopping, "upper_quantile", lambda *a: calls.append(1) or exact(*a))
    rng = np.random.default_rng(0)
    n = rng.integers(50, 400, 1000).astype(float)
    s = np.round(n * rng.beta(2, 5, 1000))
    a, b = 1 + s, 1 + n - s
    skip = int(np.argmax(a / (a + b)))
    got = stopping._max_upper(a, b, skip, 0.025)
    q = stats.beta(a, b).ppf(0.975)
    q[skip] = -np.inf
    assert got == pytest.approx(q.max(), abs=1e-9)
    assert 1 <= len(calls) <= 70, len(calls)
