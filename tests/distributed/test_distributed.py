"""The distributed planner on the session's local Ray instance (2 CPUs).

Starting an actor costs seconds on this machine, so the plans share one set of
warm actors (each plan re-sends its source and configuration, as after a
restart), and several tests check each plan's result. Plans that start and
kill their own actors, and their placement groups, are in test_reservations.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from mabgrasp.errors import ClusterError, ConfigError
from mabgrasp.planning.planner import PlanResult

pytestmark = pytest.mark.ray

BUDGET = 3000
#: The planted best arm of the ``clear_arms`` fixture (see conftest).
BEST_ARM = 37


@pytest.fixture(scope="module")
def warm(ray_session):
    from mabgrasp.distributed import WarmActors

    with WarmActors() as actors:
        yield actors


def _plan(source, **kw):
    from mabgrasp.distributed import plan_distributed

    args = {"policy": "thompson", "max_pulls": BUDGET, "seed": 5}
    args.update(kw)
    policy = args.pop("policy")
    return plan_distributed(source, policy, **args)


def _counted(result: PlanResult) -> int:
    return result.extra["samples_evaluated"]


@pytest.fixture(scope="module")
def batch_runs(ray_session, warm, clear_arms):
    seen = []

    def watch(plan, r):
        if r % 40 == 0:
            seen.append(plan.coordinator.progress())

    two = _plan(clear_arms, scheme="batch", workers=2, arms_per_round=8, on_round=watch,
                actors=warm)
    one = _plan(clear_arms, scheme="batch", workers=1, arms_per_round=8, actors=warm)
    return two, one, seen


@pytest.fixture(scope="module")
def split_run(ray_session, warm, clear_arms):
    # Warm or fresh actors give the same answer: test_reservations (fresh
    # workers need CPUs, which the warm ones hold here).
    return _plan(clear_arms, scheme="split", arms_per_round=2, actors=warm)


def _same(a: PlanResult, b: PlanResult) -> None:
    assert a.best_arm == b.best_arm
    assert a.pulls == b.pulls
    assert a.p_f == b.p_f and a.ci_low == b.ci_low and a.ci_high == b.ci_high
    assert a.stop_reason == b.stop_reason
    for key in ("pulls", "best", "mean"):
        np.testing.assert_array_equal(a.trace[key], b.trace[key])


def test_batch_finds_the_clear_winner_and_counts_every_sample(batch_runs):
    r, _, _ = batch_runs
    assert isinstance(r, PlanResult)
    assert r.best_arm == BEST_ARM
    assert r.pulls == BUDGET and r.stop_reason == "budget"
    assert _counted(r) == BUDGET  # sum(alpha + beta - 2) at the coordinator
    assert sum(r.extra["worker_samples"]) == BUDGET  # no fault: nothing evaluated twice
    assert r.extra["duplicates_ignored"] == 0 and r.extra["resubmitted_batches"] == 0
    assert r.extra["rounds"] == BUDGET // 8
    assert r.ci_low < 0.85 < r.ci_high
    assert r.extra["scheme"] == "batch" and r.extra["workers"] == 2
    assert r.wall_s > 0 and "ray_startup_s" in r.extra and "setup_s" in r.extra
    # The trace is monotone in pulls and ends at the result.
    assert np.all(np.diff(r.trace["pulls"]) > 0) and r.trace["pulls"][-1] == BUDGET
    assert r.trace["best"][-1] == r.best_arm


def test_batch_is_reproducible_for_any_worker_count(batch_runs):
    two, one, _ = batch_runs
    _same(two, one)
    assert sum(one.extra["worker_samples"]) == BUDGET


def test_progress_is_visible_while_running(batch_runs):
    _, _, seen = batch_runs
    assert len(seen) >= 3
    pulls = [p["pulls"] for p in seen]
    assert pulls == sorted(pulls) and pulls[-1] > 0 and pulls[-1] < BUDGET
    later = [p for p in seen if p["best"] is not None]
    assert later and all(0.0 <= p["ci_low"] <= p["mean"] <= p["ci_high"] <= 1.0 for p in later)


def test_split_finds_the_clear_winner_with_a_contest(split_run):
    r = split_run
    x = r.extra
    assert r.best_arm == BEST_ARM
    assert r.pulls == BUDGET and _counted(r) == BUDGET
    # The subsets sampled their own arms, contest included: no sample workers.
    assert x["worker_samples"] == []
    assert sum(x["subset_samples"]) == BUDGET
    assert x["subsets"] == 2 and sum(x["subset_sizes"]) == 200
    assert x["contest_pulls"] == 150 and BEST_ARM in x["leaders"]
    assert x["subset_restores"] == 0 and x["duplicates_ignored"] == 0


def test_split_ttts_three_subsets_stops_on_interval(warm, clear_arms):
    r = _plan(clear_arms, policy="ttts", scheme="split", workers=2, arms_per_round=3,
              max_pulls=20_000, epsilon=0.12, round_pulls=300, actors=warm)
    assert r.best_arm == BEST_ARM
    assert r.stop_reason == "interval"
    assert r.pulls < 20_000
    assert _counted(r) == r.pulls == sum(r.extra["subset_samples"])
    # Interval width of the best arm was below epsilon when the rule fired;
    # the extra round and the contest only narrow it.
    assert r.ci_high - r.ci_low < 0.12
    assert len(r.extra["leaders"]) == 3


def test_batch_gittins_top_m_with_separation(warm, clear_arms):
    r = _plan(clear_arms, policy="gittins", scheme="batch", workers=2, arms_per_round=4,
              max_pulls=6000, epsilon=0.2, rule="separation", rounds_in_flight=1, actors=warm)
    assert r.best_arm == BEST_ARM
    assert r.stop_reason == "separation" and r.pulls < 6000
    assert _counted(r) == r.pulls == sum(r.extra["worker_samples"])


# -- the grasp sampler on the pool ---------------------------------------------


@pytest.fixture(scope="module")
def small_problem():
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    return build_problem(builtin_shape("box"), n_grasps=40, seed=2)


def test_pool_rewards_equal_serial_rewards(ray_session, warm, small_problem):
    from mabgrasp.distributed import SamplePool

    rng = np.random.default_rng(0)
    arms = rng.integers(0, 40, size=3000)
    pulls = rng.integers(0, 400, size=3000)
    expected = small_problem.sampler(4).pull(arms, pulls)
    ref = ray_session.put(small_problem.sampler(4))
    # Not loaded up front: the workers hold another plan's source, and the
    # pool must notice and re-send this one.
    pool = SamplePool(warm.workers_for(2), ref, warm.next_version())
    chunks = np.array_split(np.arange(3000), 7)
    got = pool.map([(i, arms[c], pulls[c]) for i, c in enumerate(chunks)])
    np.testing.assert_array_equal(np.concatenate(got), expected)
    assert pool.stats.samples == 3000 and pool.stats.batches == 7
    assert pool.stats.reloads >= 1 and pool.stats.resubmitted == 0


def test_brute_force_distributed_equals_serial(warm, small_problem):
    from mabgrasp.distributed import brute_force_distributed

    bf = brute_force_distributed(small_problem, 80, workers=2, seed=3,
                                 target_batch_samples=500, actors=warm)
    serial = small_problem.sampler(3).brute_force(80)
    np.testing.assert_array_equal(bf.p_f, serial.p_f)
    assert bf.n_samples == 80 and bf.extra["samples"] == 40 * 80
    assert bf.extra["batches"] > 2 and sum(bf.extra["worker_samples"]) == 40 * 80


def test_plan_on_a_grasp_problem_uses_the_serial_rewards(warm, small_problem):
    r = _plan(small_problem, scheme="batch", workers=2, arms_per_round=4, max_pulls=600,
              seed=7, actors=warm)
    assert r.grasp is not None and len(r.grasp["j1"]) == 2
    n = r.extra["best_arm_pulls"]
    assert n > 0
    # The best arm's j-th pull is pull j of the serial sampler, j = 0 .. n-1.
    rewards = small_problem.sampler(7).pull(np.full(n, r.best_arm), np.arange(n))
    assert r.p_f == pytest.approx((1 + rewards.sum()) / (2 + n), abs=1e-12)
    assert _counted(r) == 600


# -- bad input --------------------------------------------------------------------


@pytest.mark.parametrize("kw, match", [
    ({"workers": 0}, "workers"),
    ({"arms_per_round": 0}, "arms_per_round"),
    ({"arms_per_round": 201}, "arms_per_round"),
    ({"scheme": "star"}, "scheme"),
    ({"max_pulls": 0}, "max_pulls"),
    ({"epsilon": 1.5}, "epsilon"),
    # A worker computes: it reserves a CPU (a bundle of the placement group).
    ({"actor_options": {"subset": {"num_cpus": 0}}}, "num_cpus"),
    ({"actor_options": {"worker": {"scheduling_strategy": "SPREAD"}}}, "scheduling_strategy"),
])
def test_bad_input_is_a_one_line_config_error(clear_arms, kw, match):
    with pytest.raises(ConfigError, match=match) as info:
        _plan(clear_arms, **kw)
    assert "\n" not in str(info.value)


def test_unknown_policy_is_a_config_error(clear_arms):
    with pytest.raises(ConfigError, match="policy"):
        _plan(clear_arms, policy="nope")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_address_is_a_one_line_cluster_error(ray_session, clear_arms):
    before = ray_session.available_resources().get("CPU", 0)
    with pytest.raises(ClusterError, match="cannot reach") as info:
        _plan(clear_arms, address=f"127.0.0.1:{_free_port()}")
    assert "\n" not in str(info.value)
    assert ray_session.is_initialized()  # the caller's own connection is untouched
    assert ray_session.available_resources().get("CPU", 0) == before


def test_cli_unreachable_address_exits_with_one_line():
    import subprocess
    import sys
    from pathlib import Path

    import mabgrasp

    # Run from the checkout, so the subprocess imports this mabgrasp.
    repo = Path(mabgrasp.__file__).resolve().parents[1]
    port = _free_port()
    proc = subprocess.run(
        [sys.executable, "-m", "mabgrasp.cli.main", "plan", "disc", "--grasps", "20",
         "--max-pulls", "50", "--parallel", "batch", "--address", f"127.0.0.1:{port}",
         "--no-progress"],
        capture_output=True, text=True, timeout=120, cwd=repo,
        env={**__import__("os").environ, "RAY_USAGE_STATS_ENABLED": "0"},
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("mabgrasp: error:")
    assert "cannot reach" in lines[0]


def test_connect_rejects_malformed_addresses():
    from mabgrasp.distributed.session import parse_address

    assert parse_address("ray://head:10001") == ("head", 10001)
    assert parse_address("10.0.0.1:6379") == ("10.0.0.1", 6379)
    assert parse_address("auto") is None
    for bad in ("", "nohost", "host:port", "host:0"):
        with pytest.raises(ConfigError):
            parse_address(bad)


@pytest.mark.parametrize("policy", ["thompson", "pruning", "kl-lucb"])
def test_batch_of_one_arm_reproduces_the_serial_planner_pull_for_pull(warm, clear_arms,
                                                                       policy):
    # One decision step serves both loops: with M = 1 and no pipelining, the
    # batch scheme must make the serial planner's decisions, from the same
    # decision stream, and end with its posterior arm by arm.
    import hashlib

    from mabgrasp.planning.planner import Planner, build_stopping

    serial = Planner(clear_arms, policy, build_stopping(600), seed=5, fused=False)
    serial.run()
    h = hashlib.sha256(np.ascontiguousarray(serial.posterior.alpha).tobytes())
    h.update(np.ascontiguousarray(serial.posterior.beta).tobytes())
    r = _plan(clear_arms, policy=policy, scheme="batch", workers=1, arms_per_round=1,
              rounds_in_flight=1, max_pulls=600, actors=warm)
    assert r.pulls == 600
    assert r.extra["posterior_sha256"] == h.hexdigest()


def test_distributed_plan_verifies_its_grasp_with_fresh_samples(warm, clear_arms):
    from mabgrasp.planning.verify import verify

    r = _plan(clear_arms, scheme="split", arms_per_round=2, max_pulls=1000, actors=warm,
              verify_pulls=300)
    assert r.verified is not None and r.verified.pulls == 300
    assert r.verified == verify(clear_arms, r.best_arm, 300)  # the same fresh samples
    assert r.pulls == 1000  # not counted in the plan's pulls
    with pytest.raises(ConfigError):
        _plan(clear_arms, scheme="split", arms_per_round=2, max_pulls=100, actors=warm,
              verify_pulls=-1)


def test_get_each_puts_a_lost_actors_failure_in_its_place(ray_session):
    from mabgrasp.distributed.ray_helpers import get_each

    @ray_session.remote(num_cpus=0)
    class Echo:
        def value(self, x):
            return x

    alive, lost = Echo.remote(), Echo.remote()
    assert get_each([alive.value.remote(1), lost.value.remote(2)]) == [1, 2]
    ray_session.kill(lost)
    # ray.kill is asynchronous: the actor may answer a call or two before it goes.
    deadline = time.monotonic() + 60
    while True:
        out = get_each([alive.value.remote(3), lost.value.remote(4)])
        if isinstance(out[1], BaseException) or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    assert out[0] == 3 and isinstance(out[1], ray_session.exceptions.RayActorError)
    # Not a lost actor: raised. (No CPU asked: the module's warm actors hold both.)
    with pytest.raises(ZeroDivisionError):
        get_each([alive.value.remote(3),
                  ray_session.remote(num_cpus=0)(lambda: 1 / 0).remote()])
