import numpy as np
import pytest

from mabgrasp.bandits import BernoulliArms, BetaPosterior, Budget, IntervalWidth, Separation
from mabgrasp.errors import ConfigError
from mabgrasp.planning.planner import Planner, build_stopping


def test_interval_width_rule_eq5():
    post = BetaPosterior.from_arrays(np.array([400.0, 1.0]), np.array([100.0, 1.0]))
    assert IntervalWidth(0.1).should_stop(post, 0, 500)  # width ~0.07
    assert not IntervalWidth(0.05).should_stop(post, 0, 500)
    assert not IntervalWidth(0.1).should_stop(post, 1, 500)


def test_separation_rule():
    clear = BetaPosterior.from_arrays(np.array([900.0, 100.0, 50.0]),
                                      np.array([100.0, 900.0, 950.0]))
    assert Separation(0.01).should_stop(clear, 0, 3000)
    close = BetaPosterior.from_arrays(np.array([60.0, 58.0]), np.array([40.0, 42.0]))
    assert not Separation(0.01).should_stop(close, 0, 200)
    # An arm never pulled has a wide interval: no stop.
    unpulled = BetaPosterior.from_arrays(np.array([900.0, 1.0]), np.array([100.0, 1.0]))
    assert not Separation(0.01).should_stop(unpulled, 0, 1000)


def test_rules_compose_and_name_what_fired():
    stop = Budget(10) | IntervalWidth(0.5)
    post = BetaPosterior(2)
    assert stop.which(post, 0, 10) == "budget"
    assert stop.which(post, 0, 3) is None


def test_planner_stops_early_by_interval_and_is_anytime():
    arms = BernoulliArms(np.r_[np.full(9, 0.2), 0.95], seed=0)
    r = Planner(arms, "thompson", build_stopping(50_000, 0.1), seed=0).run()
    assert r.stop_reason == "interval" and r.pulls < 50_000
    assert r.ci_high - r.ci_low < 0.1
    p = Planner(arms, "thompson", build_stopping(2000), seed=4, check_every=10)
    part = p.run(max_steps=700)
    assert part.stop_reason == "paused" and part.pulls == 700
    full = p.run()
    one_shot = Planner(arms, "thompson", build_stopping(2000), seed=4, check_every=10).run()
    assert full.pulls == one_shot.pulls == 2000
    assert np.array_equal(full.trace["best"], one_shot.trace["best"])


def test_bad_rules():
    with pytest.raises(ConfigError, match="max_pulls"):
        Budget(0)
    with pytest.raises(ConfigError, match="epsilon"):
        IntervalWidth(1.2)
    with pytest.raises(ConfigError, match="epsilon"):
        Separation(0)


def test_pruned_max_upper_bound_equals_the_full_maximum():
    from scipy import special

    from mabgrasp.bandits.stopping import _max_upper

    rng = np.random.default_rng(5)
    for _ in range(20):
        k = 300
        a = 1.0 + rng.integers(0, 400, k).astype(float)
        b = 1.0 + rng.integers(0, 400, k).astype(float)
        skip = int(rng.integers(0, k))
        full = special.betaincinv(a, b, 0.975)
        full[skip] = -np.inf
        assert abs(_max_upper(a, b, skip, 0.025) - full.max()) < 1e-9
