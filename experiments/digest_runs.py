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
    python experiments/digest_runs.py --pin [--ray]

``--pin`` computes the pinned digests of :mod:`mabgrasp.experiments.digests`
(built-in shape, no data needed; ``--ray`` adds the distributed ones, starting
a local Ray) and records them in ``tests/results_pins.json`` under the current
``RESULTS_VERSION``. Pins are a history, one entry per version: a version
already pinned is never rewritten, so a moved digest needs a bump of
``mabgrasp/version.py`` first.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
from paths import KIMIA99

from mabgrasp.bandits import BernoulliArms
from mabgrasp.bandits.registry import make_policy
from mabgrasp.experiments.digests import result_digest
from mabgrasp.planning.planner import Planner, build_stopping

#: The eight policies of the digest, in its fixed order.
RUNS = ("uniform", "pruning", "thompson", "gittins", "ttts", "bayes-ucb", "kl-lucb", "halving")
SHAPE = KIMIA99 / "trainimage9_3.png"


_digest = result_digest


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


PINS = Path(__file__).resolve().parents[1] / "tests" / "results_pins.json"


def pin(with_ray: bool) -> int:
    """Record the pinned digests under the current results version."""
    from mabgrasp.experiments.digests import distributed_digests, serial_digests
    from mabgrasp.version import RESULTS_VERSION

    digests = {"serial": serial_digests()}
    if with_ray:
        import ray

        from mabgrasp.bandits import BernoulliArms

        means = np.linspace(0.1, 0.6, 200)
        means[37] = 0.85
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            digests["distributed"] = distributed_digests(BernoulliArms(means, seed=11))
        finally:
            ray.shutdown()
    pins = json.loads(PINS.read_text()) if PINS.exists() else {"versions": {}}
    entry = pins["versions"].setdefault(str(RESULTS_VERSION), {})
    for part, values in digests.items():
        old = entry.get(part)
        if old is not None and old != values:
            moved = sorted(k for k in values if old.get(k) != values[k])
            print(f"digests moved under RESULTS_VERSION {RESULTS_VERSION}: {', '.join(moved)}; "
                  "bump mabgrasp/version.py and pin again", file=sys.stderr)
            return 1
        entry[part] = values
    PINS.write_text(json.dumps(pins, indent=1, sort_keys=True) + "\n")
    print(f"pinned {sum(map(len, entry.values()))} digests under {RESULTS_VERSION} in {PINS}")
    return 0


if __name__ == "__main__":
    if "--pin" in sys.argv:
        sys.exit(pin("--ray" in sys.argv))
    sys.exit(main())
