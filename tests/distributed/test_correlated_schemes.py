"""The correlated policies in the batch and split schemes (issue 15)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from mabgrasp.bandits import BetaPosterior
from mabgrasp.bandits.registry import make_policy
from mabgrasp.planning.planner import assign_pull_indices
from mabgrasp.rng import TAG_PLANNER, generator

pytestmark = pytest.mark.ray

BUDGET = 300


@pytest.fixture(scope="module")
def warm(ray_session):
    from mabgrasp.distributed import WarmActors

    with WarmActors() as actors:
        yield actors


def _serial_decisions(problem, name: str, seed: int, budget: int):
    """The serial planner's Python step (select, pull, update, observe), one
    arm a decision, from its policy stream, without its check points."""
    from mabgrasp.bandits.context import PolicyContext

    src = problem.sampler(seed)
    pol = make_policy(name)
    pol.prepare(PolicyContext.for_source(src, budget, seed))
    post = BetaPosterior(src.n_arms)
    counts = np.zeros(src.n_arms, np.int64)
    rng = generator(seed, TAG_PLANNER)
    for _ in range(budget):
        arms = pol.select(post, rng, 1)
        r = src.pull(arms, assign_pull_indices(counts, arms))
        post.update(arms, r)
        pol.observe(arms, r, post)
    return pol, post


@pytest.mark.parametrize("name", ["thompson-corr", "ttts-corr"])
def test_batch_with_one_arm_a_round_is_the_serial_run(warm, fish_problem, name):
    from mabgrasp.distributed import plan_distributed

    pol, post = _serial_decisions(fish_problem, name, 5, BUDGET)
    assert pol.correlated
    res = plan_distributed(fish_problem, name, scheme="batch", workers=1, arms_per_round=1,
                           rounds_in_flight=1, max_pulls=BUDGET, seed=5, actors=warm)
    h = hashlib.sha256(np.ascontiguousarray(post.alpha).tobytes())
    h.update(np.ascontiguousarray(post.beta).tobytes())
    # The same rewards on the same arms, pull for pull.
    assert res.extra["posterior_sha256"] == h.hexdigest()
    assert res.pulls == BUDGET


def test_split_runs_are_reproducible_and_keep_neighbours_in_a_subset(warm, fish_problem):
    from mabgrasp.distributed import plan_distributed

    runs = [plan_distributed(fish_problem, "thompson-corr", scheme="split", workers=w,
                             arms_per_round=2, max_pulls=1200, seed=3, actors=warm)
            for w in (1, 2)]
    assert runs[0].extra["posterior_sha256"] == runs[1].extra["posterior_sha256"]
    assert runs[0].best_arm == runs[1].best_arm
    assert sum(runs[0].extra["subset_sizes"]) == fish_problem.candidates.angles.size
