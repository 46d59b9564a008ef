"""Digests of 16 planner runs: the check that a refactoring changed no result.

Eight policies, each on synthetic Bernoulli arms and on a real shape (Kimia-99
``trainimage9_3``, live sampler), with the Python loop and the fused paths as
the planner chooses. Prints one MD5 per run (of the trace arrays and the result
fields that a seed determines) and one over all sixteen. Then, apart (the
sixteen's digest stays comparable with earlier ones), four runs of the
``original`` protocol's kind: a replayed table with every arm pulled once first
(the fused cached path entered with counts already non-zero). Run it before and
after a change: the same seed must give the same digests.

    python experiments/digest_runs.py
"""

from __future__ import annotations

import hashlib
import sys

import numpy as np
from paths import KIMIA99

from mabgrasp.bandits import BernoulliArms
from mabgrasp.bandits.registry import make_policy
from mabgrasp.planning.planner import Planner, build_stopping

#: The eight policies of the digest, in its fixed order.
RUNS = ("uniform", "pruning", "thompson", "gittins", "ttts", "bayes-ucb", "kl-lucb", "halving")
SHAPE = KIMIA99 / "trainimage9_3.png"


def _digest(result) -> str:
    h = hashlib.md5()
    for key in ("pulls", "best", "mean", "ci_low", "ci_high"):
        h.update(np.ascontiguousarray(result.trace[key]).tobytes())
    h.update(repr((result.best_arm, result.p_f, result.ci_low, result.ci_high, result.pulls,
                   result.stop_reason)).encode())
    return h.hexdigest()


def sources():
    """The two reward sources: synthetic arms and the live sampler of a real shape."""
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import load_shape

    rng = np.random.default_rng(0)
    yield "synthetic", BernoulliArms(rng.beta(2, 5, size=300), seed=3), 3000
    problem = build_problem(load_shape(SHAPE), n_grasps=200, seed=0)
    yield "trainimage9_3", problem.sampler(0), 2000


def main() -> int:
    total = hashlib.md5()
    for label, source, budget in sources():
        for name in RUNS:
            planner = Planner(source, make_policy(name), build_stopping(budget), seed=7,
                              check_every=50)
            d = _digest(planner.run())
            total.update(d.encode())
            print(f"{label:14s} {name:10s} {d}")
    print(f"all 16         {total.hexdigest()}")
    replay = hashlib.md5()
    for name, result in replay_runs():
        d = _digest(result)
        replay.update(d.encode())
        print(f"{'replay, init 1':14s} {name:10s} {d}")
    print(f"all 4 replays  {replay.hexdigest()}")
    return 0


def replay_runs():
    """Thompson, top-two, Gittins and thompson-corr on a (300, 1000) outcome table
    replayed in order (:class:`~mabgrasp.experiments.replay.SharedTableSource`),
    every arm pulled once first, 2,000 pulls."""
    from mabgrasp.experiments.replay import SharedTableSource
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import load_shape

    problem = build_problem(load_shape(SHAPE), n_grasps=300, seed=5)
    table = problem.sampler(5).outcome_table(1000).outcomes
    for name in ("thompson", "ttts", "gittins", "thompson-corr"):
        planner = Planner(SharedTableSource(table, problem), make_policy(name),
                          build_stopping(2000), seed=5, check_every=50, init_pulls=1)
        yield name, planner.run()


if __name__ == "__main__":
    sys.exit(main())
