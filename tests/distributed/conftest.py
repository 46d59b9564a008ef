"""Fixtures for the distributed planner tests.

``ray_session`` and ``local_ray_init`` are in ``tests/conftest.py`` (the CLI
tests plan folders on the same in-process Ray instance).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

#: The planted best arm of ``clear_arms`` (the test modules repeat it).
BEST_ARM = 37


@pytest.fixture(scope="session")
def clear_arms():
    """200 Bernoulli arms with a clear winner (arm 37: 0.85, the rest <= 0.6)."""
    from mabgrasp.bandits import BernoulliArms

    means = np.linspace(0.1, 0.6, 200)
    means[BEST_ARM] = 0.85
    return BernoulliArms(means, seed=11)
