"""The fused loop driver (:class:`mabgrasp.planning.fused.FusedLoop`) on a whole problem
and on an arm subset's view: every reward it reports is the source's reward of
(global arm, pull index), so where a pull is decided changes no answer."""

import numpy as np
import pytest

from mabgrasp.bandits import make_policy
from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.distributed.subset import SubsetSource
from mabgrasp.models.outcomes import OutcomeTable
from mabgrasp.planning.fused import FusedLoop, fused_mode
from mabgrasp.rng import generator, generator_key


def _run_subset(source, ids, policy, n_pulls, room, seed=0):
    view = SubsetSource(source, ids)
    pol = make_policy(policy)
    pol.prepare(PolicyContext(ids.size, n_pulls, seed=seed))
    mode = fused_mode(view, pol)
    loop = FusedLoop(view, pol, mode, cache_width=4)
    post = BetaPosterior(ids.size)
    counts = np.zeros(ids.size, np.int64)
    rng = generator(seed, 0)
    arms, rewards = [], []
    while sum(a.size for a in arms) < n_pulls:
        a, r, _, _ = loop.run(generator_key(rng), post, counts, min(room, n_pulls - sum(
            x.size for x in arms)))
        arms.append(a.copy())
        rewards.append(r.copy())
    return mode, np.concatenate(arms), np.concatenate(rewards), post, counts


def _pull_indices(arms: np.ndarray, n: int) -> np.ndarray:
    """The pull index of each pull: how often its arm was pulled before."""
    seen = np.zeros(n, np.int64)
    j = np.empty_like(arms)
    for i, a in enumerate(arms):
        j[i] = seen[a]
        seen[a] += 1
    return j


@pytest.mark.parametrize("policy", ["thompson", "thompson-corr"])
def test_subset_view_on_the_live_sampler_gives_the_global_arms_rewards(fish_problem, policy):
    sampler = fish_problem.sampler(0)
    ids = np.sort(np.random.default_rng(2).permutation(sampler.n_arms)[:70])
    mode, arms, rewards, post, counts = _run_subset(sampler, ids, policy, 1200, room=97)
    assert mode == "live"
    assert arms.size == 1200 and counts.sum() == 1200
    j = _pull_indices(arms, ids.size)
    # A fresh sampler: the rewards are pure functions of (global arm, pull).
    expect = fish_problem.sampler(0).pull(ids[arms], j)
    np.testing.assert_array_equal(rewards, expect)
    np.testing.assert_array_equal(post.alpha - 1, np.bincount(arms, rewards, ids.size))
    # Not all of the same arm: the loop decided, it did not replay one arm.
    assert np.unique(arms).size > 5


def test_subset_view_on_a_table_refills_by_global_arm():
    rng = np.random.default_rng(1)
    table = OutcomeTable(rng.random((40, 30)) < rng.random(40)[:, None])
    ids = np.array([3, 7, 8, 20, 31, 39])
    mode, arms, rewards, _, counts = _run_subset(table, ids, "thompson", 400, room=33)
    assert mode == "cached"
    j = _pull_indices(arms, ids.size)
    np.testing.assert_array_equal(rewards, table.outcomes[ids[arms], j % 30])
    np.testing.assert_array_equal(counts, np.bincount(arms, minlength=ids.size))


def test_fused_mode_needs_a_fused_policy_and_a_fast_source(fish_problem):
    sampler = fish_problem.sampler(0)
    assert fused_mode(sampler, make_policy("gittins")) is None
    assert fused_mode(sampler, make_policy("thompson")) == "live"
    assert fused_mode(fish_problem.sampler(0, crn=False), make_policy("thompson")) is None
