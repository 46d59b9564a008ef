"""Every actor that computes reserves the CPU it uses (issue 22, item 5), in a
placement group reserved whole before the workers start.

Ray places actors by what they reserve: an actor that runs the fused loop at
``num_cpus=0`` lets a node be oversubscribed, and actors that each ask for a
CPU start one by one, so a cluster too small leaves a plan waiting with some
of them started. Here each plan starts its own workers on the session's 2-CPU
instance (no warm actors, so nothing else holds CPUs); the round hook reads
Ray's free CPUs and placement groups while the plan runs.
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


def _groups() -> list[dict]:
    """The session's placement groups that are not removed (pending ones too)."""
    from ray.util import placement_group_table

    return [g for g in placement_group_table().values() if g["state"] != "REMOVED"]


def _wait_no_groups(timeout_s: float = 30.0) -> list[dict]:
    # Removing a group is asynchronous too.
    deadline = time.monotonic() + timeout_s
    while _groups() and time.monotonic() < deadline:
        time.sleep(0.1)
    return _groups()


def _bundles_in_use(ray, group: dict) -> list[bool]:
    """Whether each bundle of ``group`` is taken (Ray lists a bundle's CPU as
    ``CPU_group_<i>_<id>`` among the free resources while it is not)."""
    free = ray.available_resources()
    gid = group["placement_group_id"]
    return [free.get(f"CPU_group_{i}_{gid}", 0.0) == 0.0 for i in range(len(group["bundles"]))]


def _wait_dead(ray, actors, timeout_s: float = 60.0) -> None:
    from ray.exceptions import RayActorError

    # ray.kill is asynchronous: an actor may answer a call or two before it goes.
    for actor in actors:
        deadline = time.monotonic() + timeout_s
        with pytest.raises(RayActorError):
            while time.monotonic() < deadline:
                ray.get(actor.node_id.remote(), timeout=60)
                time.sleep(0.2)


@pytest.mark.parametrize("scheme, workers, m, reserved", [
    ("batch", 2, 8, 2), ("batch", 1, 8, 1), ("split", 2, 3, 2), ("split", 1, 3, 1),
    ("split", 2, 1, 1),
])
def test_a_plan_reserves_one_cpu_per_worker_actor(ray_session, clear_arms, scheme, workers, m,
                                                  reserved):
    """While the plan runs its workers hold one placement group of one
    ``{"CPU": 1}`` bundle each, PACK, every bundle taken; when it returns the
    group is removed, its workers are dead and the CPUs free. Fails on a group
    left behind (or workers that outlive it), on workers started beside the
    group rather than in it (its bundles stay free, other CPUs are taken), and
    on a group of the wrong size or strategy."""
    from mabgrasp.distributed import plan_distributed

    assert _wait_free(ray_session, TOTAL) == TOTAL
    assert _wait_no_groups() == []
    seen, groups, used, started = [], [], [], []

    def during(plan, r):
        if r == 1:
            seen.append((_wait_free(ray_session, TOTAL - reserved, 10.0), len(plan.actors)))
            groups.extend(_groups())
            used.extend(_bundles_in_use(ray_session, g) for g in groups)
            started.extend(plan.actors)

    r = plan_distributed(clear_arms, "thompson", scheme=scheme, workers=workers,
                         arms_per_round=m, max_pulls=800, seed=2, on_round=during)
    assert r.pulls == 800
    assert seen == [(TOTAL - reserved, reserved)]
    [group] = groups
    assert group["state"] == "CREATED" and group["strategy"] == "PACK"
    assert list(group["bundles"].values()) == [{"CPU": 1.0}] * reserved
    assert used == [[True] * reserved]  # each worker in a bundle of its own
    assert _wait_no_groups() == []  # removed when the plan ended
    _wait_dead(ray_session, started)
    assert _wait_free(ray_session, TOTAL) == TOTAL  # given back when the plan ends


def test_split_answer_does_not_depend_on_how_many_workers_host_the_subsets(ray_session,
                                                                         clear_arms):
    """One answer with one or two warm hosts, or fresh ones. The warm pool keeps a
    placement group for each set of workers it started (one, then one more),
    alive across plans and through a worker's restart, which comes back in its
    own bundle; closing the pool removes them (fails on a pool that frees its
    groups after each plan, or never)."""
    from mabgrasp.distributed import WarmActors, plan_distributed

    assert _wait_free(ray_session, TOTAL) == TOTAL
    with WarmActors() as warm:
        runs = [plan_distributed(clear_arms, "thompson", scheme="split", workers=w,
                                 arms_per_round=3, max_pulls=1200, seed=4, actors=warm)
                for w in (1, 2)]
        groups = _groups()
        assert [list(g["bundles"].values()) for g in groups] == [[{"CPU": 1.0}]] * 2
        assert [_bundles_in_use(ray_session, g) for g in groups] == [[True], [True]]
        ray_session.kill(warm.workers[0], no_restart=False)  # Ray restarts it
        assert _ping_after_restart(ray_session, warm.workers[0]) == 0
        assert [_bundles_in_use(ray_session, g) for g in _groups()] == [[True], [True]]
        assert _free(ray_session) == 0.0
    assert _wait_no_groups() == []
    assert _wait_free(ray_session, TOTAL) == TOTAL
    runs.append(plan_distributed(clear_arms, "thompson", scheme="split", workers=2,
                                 arms_per_round=3, max_pulls=1200, seed=4))
    # Three subsets on one worker, then on two (subset 2 shares worker 0).
    assert [x.extra["subset_hosts"] for x in runs] == [1, 2, 2]
    assert len({x.extra["posterior_sha256"] for x in runs}) == 1
    assert len({(x.best_arm, x.p_f, x.ci_low) for x in runs}) == 1


def _ping_after_restart(ray, actor, timeout_s: float = 120.0) -> int:
    from ray.exceptions import RayActorError

    time.sleep(1.0)  # ray.kill is asynchronous
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return ray.get(actor.ping.remote(), timeout=timeout_s)
        except RayActorError:  # a call that reached it while it went
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def _hold(ray, cpus: int):
    """A placement group holding ``cpus`` of the session's CPUs (no actors)."""
    from ray.util import placement_group

    pg = placement_group([{"CPU": 1}] * cpus)
    assert pg.wait(30)
    return pg


def test_too_few_cpus_is_a_placement_error_at_once(ray_session, clear_arms):
    """More workers than the cluster has CPUs: a one-line PlacementError (a
    ClusterError) within seconds, though the setup timeout is a minute, and
    nothing left reserved or pending (fails on waiting for the timeout, or
    for ever, and on a pending group left behind, which would take the CPUs
    the moment they free up)."""
    from mabgrasp.distributed import plan_distributed
    from mabgrasp.errors import ClusterError, PlacementError

    assert _wait_free(ray_session, TOTAL) == TOTAL
    t0 = time.monotonic()
    with pytest.raises(PlacementError, match="has 2 CPUs; 3 worker actors need 3") as info:
        plan_distributed(clear_arms, "thompson", scheme="split", workers=3, arms_per_round=3,
                         max_pulls=300, setup_timeout_s=60.0)
    assert time.monotonic() - t0 < 20.0
    assert isinstance(info.value, ClusterError) and "\n" not in str(info.value)
    assert _wait_no_groups() == []
    assert _wait_free(ray_session, TOTAL) == TOTAL


def test_busy_cpus_are_a_placement_error_after_the_setup_timeout(ray_session, clear_arms):
    """The cluster has the CPUs but another group holds them: the plan waits
    ``setup_timeout_s``, then a one-line PlacementError, and its pending group
    is removed: when the holder lets go, the CPUs are free (fails on a plan
    that waits for ever, and on a pending group left behind)."""
    from ray.util import remove_placement_group

    from mabgrasp.distributed import plan_distributed
    from mabgrasp.errors import PlacementError

    assert _wait_free(ray_session, TOTAL) == TOTAL
    holder = _hold(ray_session, 2)
    try:
        t0 = time.monotonic()
        with pytest.raises(PlacementError, match="timed out after 2 s") as info:
            plan_distributed(clear_arms, "thompson", scheme="batch", workers=1,
                             max_pulls=300, setup_timeout_s=2.0)
        assert 2.0 <= time.monotonic() - t0 < 30.0
        assert "\n" not in str(info.value) and "0 of 2 CPUs free" in str(info.value)
        assert [g["placement_group_id"] for g in _groups()] == [holder.id.hex()]
    finally:
        remove_placement_group(holder)
    assert _wait_no_groups() == []
    time.sleep(1.0)  # a pending group left behind would be created by now
    assert _groups() == [] and _wait_free(ray_session, TOTAL) == TOTAL
