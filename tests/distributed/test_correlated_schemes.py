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


def _angle_arcs(angles: np.ndarray, m: int, seed: int) -> list:
    """The split the correlated policies document (``split_arms``), re-derived
    here: arms sorted by doubled axis angle from a random origin drawn first on
    the ``(seed, TAG_SPLIT)`` stream, cut into ``m`` arcs of equal counts."""
    import math

    from mabgrasp.rng import TAG_SPLIT

    rng = generator(seed, TAG_SPLIT)
    phase = np.mod(2.0 * angles + rng.uniform(0.0, 2.0 * math.pi), 2.0 * math.pi)
    return [np.sort(a) for a in np.array_split(np.argsort(phase, kind="stable"), m)]


def _kept_share(subsets: list, rows: np.ndarray, cols: np.ndarray) -> float:
    """Share of kernel neighbour pairs whose two arms share a subset."""
    which = np.empty(sum(a.size for a in subsets), np.int64)
    for s, arms in enumerate(subsets):
        which[arms] = s
    return float(np.mean(which[rows] == which[cols]))


def test_split_runs_are_reproducible_and_keep_neighbours_in_a_subset(warm, fish_problem):
    """Issue 26, item 6: besides worker-count reproducibility, the subsets the
    scheme planned on are the angle arcs of ``split_arms`` and keep most kernel
    neighbours together. With M = 2, random subsets keep a pair together with
    probability ~1/2 (over 200 random splits of these 1,016 pairs: 0.499, sd
    0.021, at most 0.571); the arcs lose only pairs across the two cuts
    (measured 0.880). Checked against the wrong
    implementation (``CorrelatedThompson.split_arms`` replaced by a random
    permutation cut in two): both subset assertions fail."""
    from mabgrasp.bandits.context import PolicyContext
    from mabgrasp.distributed import plan_distributed

    seen: list = []

    def record(plan, r):
        if not seen:
            seen.append([np.sort(a) for a in plan.scheme.subset_arms])

    runs = [plan_distributed(fish_problem, "thompson-corr", scheme="split", workers=w,
                             arms_per_round=2, max_pulls=1200, seed=3, actors=warm,
                             on_round=record if w == 1 else None)
            for w in (1, 2)]
    assert runs[0].extra["posterior_sha256"] == runs[1].extra["posterior_sha256"]
    assert runs[0].best_arm == runs[1].best_arm
    assert sum(runs[0].extra["subset_sizes"]) == fish_problem.candidates.angles.size
    [used] = seen
    expected = _angle_arcs(fish_problem.candidates.angles, 2, 3)
    assert [a.tolist() for a in used] == [a.tolist() for a in expected]
    pol = make_policy("thompson-corr")
    src = fish_problem.sampler(3)
    pol.prepare(PolicyContext.for_source(src, 1200, 3))
    rows, cols, _ = pol.lists.pairs()
    assert rows.size > 100
    # 0.8: 14 sd above the random law's 1/2, 0.08 below the measured share.
    assert _kept_share(used, rows, cols) >= 0.8
