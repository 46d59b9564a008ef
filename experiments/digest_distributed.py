"""Digests of distributed plans: the check that a change of the Ray layer
changed no result.

The plans of ``tests/distributed`` (batch and split, warm and fresh actors,
one and two workers, stopping rules, correlated Thompson, a grasp problem) and
the fault tests' fault-free references (``test_faults.py``: seed 3, 1,600
pulls), each as one MD5 of its trace, answer and the coordinator's posterior
digest, and one over all. Run it before and after a change on a local Ray
instance of 2 CPUs:

    python experiments/digest_distributed.py
"""

from __future__ import annotations

import hashlib
import os
import sys

import numpy as np

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def _arms():
    from mabgrasp.bandits import BernoulliArms

    means = np.linspace(0.1, 0.6, 200)
    means[37] = 0.85
    return BernoulliArms(means, seed=11)


def _digest(result) -> str:
    h = hashlib.md5()
    for key in ("pulls", "best", "mean", "ci_low", "ci_high"):
        h.update(np.ascontiguousarray(result.trace[key]).tobytes())
    h.update(repr((result.best_arm, result.p_f, result.ci_low, result.ci_high, result.pulls,
                   result.stop_reason, result.extra["posterior_sha256"])).encode())
    return h.hexdigest()


def runs():
    """``(label, plan_distributed kwargs)`` of every digested plan."""
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    arms = _arms()
    box = build_problem(builtin_shape("box"), n_grasps=40, seed=2)
    base = {"policy": "thompson", "max_pulls": 3000, "seed": 5}
    yield "batch w2 M8", arms, {**base, "scheme": "batch", "workers": 2, "arms_per_round": 8}
    yield "batch w1 M8", arms, {**base, "scheme": "batch", "workers": 1, "arms_per_round": 8}
    yield "split M2", arms, {**base, "scheme": "split", "arms_per_round": 2}
    yield "split ttts M3 int", arms, {**base, "policy": "ttts", "scheme": "split",
                                      "arms_per_round": 3, "max_pulls": 20_000,
                                      "epsilon": 0.12, "round_pulls": 300}
    yield "batch gittins sep", arms, {**base, "policy": "gittins", "scheme": "batch",
                                      "arms_per_round": 4, "max_pulls": 6000, "epsilon": 0.2,
                                      "rule": "separation", "rounds_in_flight": 1}
    for pol in ("thompson", "pruning", "kl-lucb"):
        yield f"batch M1 {pol}", arms, {**base, "policy": pol, "scheme": "batch",
                                        "workers": 1, "arms_per_round": 1,
                                        "rounds_in_flight": 1, "max_pulls": 600}
    yield "batch box M4", box, {**base, "scheme": "batch", "arms_per_round": 4,
                                "max_pulls": 600, "seed": 7}
    yield "split corr M2", box, {**base, "policy": "thompson-corr", "scheme": "split",
                                 "arms_per_round": 2, "max_pulls": 1500}
    yield "batch corr M4", box, {**base, "policy": "thompson-corr", "scheme": "batch",
                                 "arms_per_round": 4, "max_pulls": 1500}
    faults = {"policy": "thompson", "workers": 2, "max_pulls": 1600, "seed": 3}
    yield "faults batch ref", arms, {**faults, "scheme": "batch", "arms_per_round": 8}
    yield "faults split ref", arms, {**faults, "scheme": "split", "arms_per_round": 2,
                                     "round_pulls": 64}


def main() -> int:
    import ray

    from mabgrasp.distributed import WarmActors, plan_distributed

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    total = hashlib.md5()
    try:
        with WarmActors() as warm:
            for label, source, kw in runs():
                kw = dict(kw)
                policy = kw.pop("policy")
                d = _digest(plan_distributed(source, policy, actors=warm, **kw))
                total.update(d.encode())
                print(f"{label:20s} {d}", flush=True)
    finally:
        ray.shutdown()
    print(f"{'all':20s} {total.hexdigest()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
