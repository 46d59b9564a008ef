"""The shared outcome table of the paper's code, its truth, UCB and the protocol settings."""

import numpy as np
import pytest

from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.bandits.ucb import UCB
from mabgrasp.errors import ConfigError
from mabgrasp.experiments.curves import pulls_to_mean_below, pulls_to_mean_within
from mabgrasp.experiments.replay import (
    SharedTableSource,
    TableExhausted,
    landscape,
    replay_policy,
    table_truth,
)
from mabgrasp.experiments.setups import check_protocol, table1_cells
from mabgrasp.planning.planner import Planner, build_stopping


def test_table_truth_is_the_codes_laplace_estimate():
    out = np.array([[1, 1, 1, 0], [0, 0, 0, 0]], dtype=bool)
    np.testing.assert_allclose(table_truth(out), [(3 + 1) / 6, 1 / 6])


def test_source_replays_in_order_and_ends_past_the_table():
    rng = np.random.default_rng(0)
    out = rng.random((5, 7)) < 0.5
    src = SharedTableSource(out)
    np.testing.assert_array_equal(src.pull([2, 2, 4], [0, 6, 3]), out[[2, 2, 4], [0, 6, 3]])
    with pytest.raises(TableExhausted):
        src.pull([1], [7])
    rewards, lengths = src.rewards_ahead([0, 3], [5, 0], 4)
    np.testing.assert_array_equal(lengths, [2, 4])
    np.testing.assert_array_equal(rewards[0, :2], out[0, 5:7])
    np.testing.assert_array_equal(rewards[1], out[3, :4])


@pytest.mark.parametrize("policy", ["thompson", "gittins", "uniform"])
def test_run_ends_when_an_arm_is_used_up_and_the_choice_is_held(policy):
    # Arm 3 always succeeds, the others never: an adaptive policy pulls it
    # until its 50 samples are used up, and the run ends there.
    out = np.zeros((6, 50), dtype=bool)
    out[3] = True
    grid = np.arange(10, 2001, 10)
    planner = Planner(SharedTableSource(out), policy, build_stopping(2000), seed=1,
                      check_every=10)
    rep = replay_policy(planner, grid)
    assert rep.ended_at is not None and rep.ended_at <= 6 * 50
    assert rep.pulls_per_arm.sum() == rep.ended_at
    assert rep.pulls_per_arm.max() == 50
    after = grid >= rep.ended_at
    assert after.any()
    assert (rep.best[after] == 3).all()


def test_run_that_never_runs_out_reaches_the_horizon():
    rng = np.random.default_rng(2)
    out = rng.random((100, 1000)) < 0.5
    grid = np.arange(100, 3001, 100)
    planner = Planner(SharedTableSource(out), "uniform", build_stopping(3000), seed=0,
                      check_every=100)
    rep = replay_policy(planner, grid)
    assert rep.ended_at is None and rep.pulls_per_arm.sum() == 3000
    assert not np.isnan(rep.ci_width).any()


def test_landscape_counts_the_near_best_grasps():
    truth = np.array([1.0, 0.98, 0.95, 0.91, 0.5])
    assert landscape(truth) == {"best": 1.0, "within_3pct": 2, "within_10pct": 4}


def test_mean_curve_readings():
    grid = np.array([100, 200, 300, 400])
    curves = np.array([[0.9, 0.98, 0.96, 1.0], [1.0, 1.0, 1.0, 1.0]])
    assert pulls_to_mean_within(grid, curves) == 200
    regret = np.array([[0.1, 0.0, 0.004, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert pulls_to_mean_below(grid, regret, 1e-3) == 400
    assert pulls_to_mean_below(grid, regret + 1.0, 1e-3) == float("inf")


def test_ucb_pulls_unpulled_arms_first_then_the_highest_bound():
    post = BetaPosterior(3)
    post.update(np.array([0, 0, 1]), np.array([1, 1, 0]))
    rng = np.random.default_rng(0)
    pol = UCB()
    pol.reset(3, 100)
    assert pol.select(post, rng)[0] == 2
    post.update(np.array([2, 2]), np.array([0, 0]))
    # Every arm pulled: the argmax of mean + sqrt(6 log t / n), t = pulls + 1.
    t = 6.0
    scores = [1 + np.sqrt(6 * np.log(t) / 2), 0 + np.sqrt(6 * np.log(t) / 1),
              0 + np.sqrt(6 * np.log(t) / 2)]
    assert pol.select(post, rng)[0] == int(np.argmax(scores))


@pytest.mark.parametrize("c", [0, -1.0, float("nan"), True, "6"])
def test_ucb_rejects_bad_width(c):
    with pytest.raises(ConfigError):
        UCB(c)


def test_protocol_names_and_table1_cells():
    with pytest.raises(ConfigError, match="unknown protocol"):
        check_protocol("literal")
    cells = table1_cells("original")
    params = {c.param for c in cells}
    assert params == {"rotation", "translation", "translation (text)", "friction"}
    rot = [c.value for c in cells if c.param == "rotation"]
    assert rot == [0.03, 0.12, 0.24]
    assert [c.value for c in cells if c.param == "friction"] == [0.05, 0.2, 0.4]
    assert [c.value for c in cells if c.param == "translation"] == [1.0, 4.0, 8.0]
    for c in cells:  # no approach noise in any cell of the code's sweeps
        d = dict(c.overrides)
        assert d["sigma_psi"] == 0 and d["sigma_y"] == 0
    assert len(table1_cells("stated")) == 9
