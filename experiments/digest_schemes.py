"""Posterior digests of eight batch and split plans: the distributed schemes'
check that a refactoring changed no result (as ``digest_runs.py`` is the
serial planner's).

Thompson, top-two Thompson, thompson-corr, Gittins and KL-LUCB on the live
sampler of a Kimia-99 shape (``trainimage9_3``, K = 200) and on synthetic
Bernoulli arms (K = 300, the fused cached path), three arms a round or three
subsets, one sample worker, 3,000 pulls, on a local Ray instance. Prints the
first 16 hex digits of each plan's posterior SHA-256, its best arm and pulls.
Run it before and after a change:

    python experiments/digest_schemes.py
"""

from __future__ import annotations

import os

import numpy as np
from paths import KIMIA99

from mabgrasp.bandits import BernoulliArms
from mabgrasp.distributed import plan_distributed

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def main() -> None:
    import ray

    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import load_shape

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    shape = build_problem(load_shape(KIMIA99 / "trainimage9_3.png"), n_grasps=200, seed=0)
    arms = BernoulliArms(np.random.default_rng(0).beta(2, 5, size=300), seed=3)
    runs = [("split thompson live", shape, "thompson", "split"),
            ("split thompson-corr live", shape, "thompson-corr", "split"),
            ("split gittins live", shape, "gittins", "split"),
            ("split thompson cached", arms, "thompson", "split"),
            ("split ttts cached", arms, "ttts", "split"),
            ("batch thompson live", shape, "thompson", "batch"),
            ("batch thompson-corr cached", arms, "thompson-corr", "batch"),
            ("batch kl-lucb cached", arms, "kl-lucb", "batch")]
    try:
        for label, source, policy, scheme in runs:
            # A long set-up timeout: on a loaded machine actors start slowly.
            r = plan_distributed(source, policy, scheme=scheme, workers=1, arms_per_round=3,
                                 max_pulls=3000, seed=5, setup_timeout_s=1200)
            print(f"{label:28s} {r.extra['posterior_sha256'][:16]} best {r.best_arm} "
                  f"pulls {r.pulls}", flush=True)
    finally:
        ray.shutdown()


if __name__ == "__main__":
    main()
