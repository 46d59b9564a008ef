"""Every actor that computes reserves the CPU it uses (issue 22, item 5).

Ray places actors by what they reserve: an actor that runs the fused loop at
``num_cpus=0`` lets a node be oversubscribed. Here each plan starts its own
workers on the session's 2-CPU instance (no warm actors, so nothing else
holds CPUs) and the round hook reads Ray's free CPUs while the plan runs.
"""

from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.ray

TOTAL = 2.0


def _free(ray) -> float:
    return float(ray.available_resources().get("CPU", 0.0))


def _wait_free(ray, want: float, timeout_s: float = 60.0) -> float:
    # Killing actors (the earlier modules' warm ones, or a plan's own) is
    # asynchronous, and so is the resource view: wait for it to settle.
    deadline = time.monotonic() + timeout_s
    while _free(ray) != want and time.monotonic() < deadline:
        time.sleep(0.1)
    return _free(ray)


@pytest.mark.parametrize("scheme, workers, m, reserved", [
    ("batch", 2, 8, 2), ("batch", 1, 8, 1), ("split", 2, 3, 2), ("split", 1, 3, 1),
    ("split", 2, 1, 1),
])
def test_a_plan_reserves_one_cpu_per_worker_actor(ray_session, clear_arms, scheme, workers, m,
                                                  reserved):
    from mabgrasp.distributed import plan_distributed

    assert _wait_free(ray_session, TOTAL) == TOTAL
    seen = []

    def during(plan, r):
        if r == 1:
            seen.append((_wait_free(ray_session, TOTAL - reserved, 10.0), len(plan.actors)))

    r = plan_distributed(clear_arms, "thompson", scheme=scheme, workers=workers,
                         arms_per_round=m, max_pulls=800, seed=2, on_round=during)
    assert r.pulls == 800
    assert seen == [(TOTAL - reserved, reserved)]
    assert _wait_free(ray_session, TOTAL) == TOTAL  # given back when the plan ends


def test_split_answer_does_not_depend_on_how_many_workers_host_the_subsets(ray_session,
                                                                         clear_arms):
    from mabgrasp.distributed import WarmActors, plan_distributed

    with WarmActors() as warm:
        runs = [plan_distributed(clear_arms, "thompson", scheme="split", workers=w,
                                 arms_per_round=3, max_pulls=1200, seed=4, actors=warm)
                for w in (1, 2)]
    # Three subsets on one worker, then on two (subset 2 shares worker 0).
    assert [x.extra["subset_hosts"] for x in runs] == [1, 2]
    assert len({x.extra["posterior_sha256"] for x in runs}) == 1
    assert len({(x.best_arm, x.p_f, x.ci_low) for x in runs}) == 1


def test_too_few_cpus_is_a_cluster_error_before_any_actor_starts(ray_session, clear_arms):
    from mabgrasp.distributed import plan_distributed
    from mabgrasp.errors import ClusterError

    with pytest.raises(ClusterError, match="CPUs"):
        plan_distributed(clear_arms, "thompson", scheme="split", workers=3, arms_per_round=3,
                         max_pulls=300)
