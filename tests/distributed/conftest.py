"""Ray fixtures for the distributed planner tests.

``ray_session`` starts one local in-process Ray instance per test session
(``address="local"``, so it never attaches to another user's cluster on this
machine). The fault-tolerance module needs a multi-node ``Cluster`` of its own:
it disconnects this instance for its duration and calls :func:`init_local_ray`
again afterwards, so tests running later still find Ray up.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

#: The planted best arm of ``clear_arms`` (the test modules repeat it).
BEST_ARM = 37


def init_local_ray() -> None:
    """The one way these tests start Ray in-process."""
    import ray

    if not ray.is_initialized():
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)


@pytest.fixture(scope="session")
def ray_session():
    import ray

    init_local_ray()
    yield ray
    if ray.is_initialized():
        ray.shutdown()


@pytest.fixture(scope="session")
def local_ray_init():
    """:func:`init_local_ray`, for modules that must reconnect after their own cluster."""
    return init_local_ray


@pytest.fixture(scope="session")
def clear_arms():
    """200 Bernoulli arms with a clear winner (arm 37: 0.85, the rest <= 0.6)."""
    from mabgrasp.bandits import BernoulliArms

    means = np.linspace(0.1, 0.6, 200)
    means[BEST_ARM] = 0.85
    return BernoulliArms(means, seed=11)
