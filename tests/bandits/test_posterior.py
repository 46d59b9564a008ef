import numpy as np
import pytest

from mabgrasp.bandits import BetaPosterior, argmax_random_tie
from mabgrasp.errors import ConfigError


def test_vectorised_update_counts_repeats():
    post = BetaPosterior(4)
    post.update(np.array([0, 0, 2, 3, 0]), np.array([1, 0, 1, 1, 1]))
    assert post.alpha.tolist() == [3, 1, 2, 2]
    assert post.beta.tolist() == [2, 1, 1, 1]
    assert post.total_pulls == 5
    assert np.allclose(post.mean(), [0.6, 0.5, 2 / 3, 2 / 3])


def test_interval_is_beta_quantiles():
    from scipy import stats

    post = BetaPosterior.from_arrays(np.array([5.0]), np.array([3.0]))
    lo, hi = post.interval(0)
    assert np.isclose(lo, stats.beta(5, 3).ppf(0.025))
    assert np.isclose(hi, stats.beta(5, 3).ppf(0.975))


def test_ties_are_broken_at_random():
    rng = np.random.default_rng(0)
    v = np.array([0.1, 0.7, 0.7, 0.7, 0.2])
    picks = [int(argmax_random_tie(v, rng)[0]) for _ in range(3000)]
    counts = np.bincount(picks, minlength=5)
    assert counts[0] == counts[4] == 0
    # Each of the three tied arms ~1000 times (binomial sd ~26).
    assert np.all(np.abs(counts[1:4] - 1000) < 130)
    top2 = argmax_random_tie(np.array([3.0, 1.0, 2.0]), rng, 2)
    assert top2.tolist() == [0, 2]


def test_best_at_prior_is_not_always_arm_zero():
    post = BetaPosterior(50)
    picks = {post.best(np.random.default_rng(s)) for s in range(20)}
    assert len(picks) > 10


def test_bad_parameters_name_themselves():
    with pytest.raises(ConfigError, match="n_arms"):
        BetaPosterior(0)
    with pytest.raises(ConfigError, match="alpha0"):
        BetaPosterior(3, alpha0=-1)
    with pytest.raises(ConfigError, match="beta0"):
        BetaPosterior(3, beta0=0)
    with pytest.raises(ValueError, match="level"):
        BetaPosterior(3).interval(level=1.5)


@pytest.mark.parametrize("n", [1, 5, 5000])
def test_batch_update_counts_every_observation(n):
    rng = np.random.default_rng(n)
    arms = rng.integers(0, 300, size=n)
    rewards = rng.integers(0, 2, size=n).astype(np.uint8)
    post = BetaPosterior(300)
    post.update(arms, rewards)
    wins = np.bincount(arms, weights=rewards, minlength=300)
    pulls = np.bincount(arms, minlength=300)
    np.testing.assert_array_equal(post.alpha, 1.0 + wins)
    np.testing.assert_array_equal(post.beta, 1.0 + pulls - wins)
    with pytest.raises(ConfigError, match="arm indices"):
        post.update(np.array([300, 1]), np.array([1, 0]))
