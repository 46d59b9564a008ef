"""Fault tolerance on a simulated multi-node cluster (``ray.cluster_utils.Cluster``).

A head node (no CPUs: the driver and the coordinator) and three 1-CPU nodes on
this machine, with fast health checks so a killed node is declared dead in well
under a second. In the middle of a plan the node of a sample worker (batch
scheme), or of an arm-subset actor (split scheme), is killed without warning.
The plan must finish with the answer of the same plan without faults, and the
coordinator must have counted every evaluated sample exactly once.

This module cannot share the session's local Ray instance: it disconnects it
for its own cluster and reconnects it afterwards.
"""

from __future__ import annotations

import glob
import os
import signal
import threading
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ray, pytest.mark.slow]

BEST_ARM = 37
#: Health-check keys of Ray 2.61 (checked against the GCS binary's flag names).
FAST_HEALTH_CHECKS = {
    "health_check_initial_delay_ms": 0,
    "health_check_period_ms": 200,
    "health_check_failure_threshold": 3,
}


def _slow_arms(delay_s: float, gate: str | None = None):
    """Bernoulli arms with a clear winner whose pulls take ``delay_s`` a call.

    While the file ``gate`` exists, every pull waits at it and first leaves a
    file ``<gate>.waiting.<node id>``: the test then knows a batch is in flight
    on that node, and kills exactly that node.

    Defined in a function so that cloudpickle ships the class by value to the
    actors (this test module is not importable there).
    """
    from mabgrasp.bandits import BernoulliArms

    means = np.linspace(0.1, 0.6, 200)
    means[BEST_ARM] = 0.85

    class SlowArms:
        def __init__(self):
            self.inner = BernoulliArms(means, seed=11)

        @property
        def n_arms(self):
            return self.inner.n_arms

        def pull(self, arms, pulls):
            if gate is not None and os.path.exists(gate):
                import ray

                node = ray.get_runtime_context().get_node_id()
                with open(f"{gate}.waiting.{node}", "w") as f:
                    f.write(str(os.getpid()))
                while os.path.exists(gate):
                    time.sleep(0.005)
            time.sleep(delay_s)
            return self.inner.pull(arms, pulls)

    return SlowArms()


def _session_processes(session_name: str) -> list[int]:
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        if session_name.encode() in cmd:
            pids.append(int(entry))
    return pids


@pytest.fixture(scope="module")
def cluster(local_ray_init):
    import ray
    from ray.cluster_utils import Cluster

    was_connected = ray.is_initialized()
    if was_connected:
        ray.shutdown()
    c = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 0, "include_dashboard": False, "_system_config": FAST_HEALTH_CHECKS})
    session = c.head_node.session_name
    try:
        for _ in range(3):
            c.add_node(num_cpus=1, resources={"arms": 1})
        ray.init(address=c.address, log_to_driver=False)
        c.wait_for_nodes()
        yield c
    finally:
        ray.shutdown()
        c.shutdown()
        deadline = time.monotonic() + 20
        while _session_processes(session) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _session_processes(session)
        if was_connected:
            local_ray_init()
    assert not left, f"cluster processes left behind: {left}"


def _wait_gone(pid: int, timeout_s: float = 10.0) -> None:
    """Until process ``pid`` is gone; SIGKILL it if it outlives a second."""
    start = time.monotonic()
    sent = False
    while pid > 0 and time.monotonic() < start + timeout_s:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        if not sent and time.monotonic() > start + 1.0:
            os.kill(pid, signal.SIGKILL)
            sent = True
        time.sleep(0.01)


def _node(cluster, node_id: str):
    [node] = [n for n in cluster.list_all_nodes() if n.node_id == node_id]
    assert node is not cluster.head_node
    return node


def _run_with_kill(cluster, role: str, kill_at: int, gate_dir, **kw):
    """A reference plan, then the same plan with the node of a ``role`` actor
    killed while one of its batches is held in flight at the gate."""
    import ray

    from mabgrasp.distributed import WarmActors, plan_distributed

    killed = []
    gate = str(gate_dir / "gate")

    def kill_a_node_holding_a_batch(nodes):
        # Runs beside the driver: wait until a pull of a `role` actor waits at
        # the gate (so that actor's batch is in flight), kill its node, open.
        deadline = time.monotonic() + 60
        held = []
        while not held and time.monotonic() < deadline:
            held = [p.rsplit(".", 1)[1] for p in glob.glob(f"{gate}.waiting.*")
                    if p.rsplit(".", 1)[1] in nodes[role]]
            time.sleep(0.01)
        if held:
            killed.append((held[0], nodes))
            with open(f"{gate}.waiting.{held[0]}") as f:
                pid = int(f.read() or 0)
            cluster.remove_node(_node(cluster, held[0]), allow_graceful=False)
            # The node is dead, so is every process on it: a worker that outlived
            # its raylet would otherwise pass the opened gate and answer the
            # driver directly (under load CI saw a plan with no failure at all).
            _wait_gone(pid)
        os.remove(gate)

    def kill(plan, r):
        if r == kill_at and not threads:
            nodes = plan.actor_nodes()
            assert nodes["coordinator"] == cluster.head_node.node_id
            open(gate, "w").close()  # from here on, pulls wait at the gate
            threads.append(threading.Thread(target=kill_a_node_holding_a_batch, args=(nodes,)))
            threads[0].start()

    threads: list = []
    source = _slow_arms(0.02, gate)
    args = {"workers": 2, "max_pulls": 1600, "seed": 3,
            "actor_options": {"subset": {"resources": {"arms": 0.01}}}}
    args.update(kw)
    with WarmActors() as warm:
        reference = plan_distributed(source, "thompson", actors=warm, **args)
        faulty = plan_distributed(source, "thompson", actors=warm, on_round=kill, **args)
    assert threads, "the hook never ran"
    threads[0].join()
    assert killed, "no batch reached the gate"
    # Give the cluster back its third node for the next test.
    cluster.add_node(num_cpus=1, resources={"arms": 1})
    cluster.wait_for_nodes()
    assert ray.is_initialized()
    return reference, faulty, killed[0]


def _check(reference, faulty):
    assert faulty.best_arm == reference.best_arm == BEST_ARM
    # Lost batches were re-sent with the same (arm, pull) indices: the same
    # rewards, so the same posterior, trace and answer.
    assert faulty.pulls == reference.pulls == 1600
    assert (faulty.p_f, faulty.ci_low, faulty.ci_high) == \
        (reference.p_f, reference.ci_low, reference.ci_high)
    np.testing.assert_array_equal(faulty.trace["best"], reference.trace["best"])
    np.testing.assert_array_equal(faulty.trace["mean"], reference.trace["mean"])
    # Without faults the workers' own counters give the number of samples
    # evaluated, and the coordinator's sum(alpha + beta - 2) must match it.
    x = reference.extra
    evaluated = sum(x["worker_samples"]) + sum(x.get("subset_samples", []))
    assert x["samples_evaluated"] == evaluated
    # With a fault the coordinator ends with exactly the reference's posterior,
    # arm by arm: no batch lost, none counted twice, none given other rewards.
    assert faulty.extra["posterior_sha256"] == reference.extra["posterior_sha256"]
    assert faulty.extra["samples_evaluated"] == reference.extra["samples_evaluated"]
    assert faulty.extra["duplicates_ignored"] == 0


def test_plan_survives_losing_a_sample_worker_node(cluster, tmp_path):
    reference, faulty, (target, nodes) = _run_with_kill(
        cluster, "workers", kill_at=20, gate_dir=tmp_path, scheme="batch", arms_per_round=8)
    _check(reference, faulty)
    assert reference.extra["resubmitted_batches"] == 0
    # The killed node held a batch in flight (at the gate): it was re-sent.
    assert faulty.extra["resubmitted_batches"] >= 1
    victim = nodes["workers"].index(target)
    assert any(f"worker {victim}" in f for f in faulty.extra["worker_failures"])


def test_plan_survives_losing_an_arm_subset_actor_node(cluster, tmp_path):
    reference, faulty, (target, nodes) = _run_with_kill(
        cluster, "subsets", kill_at=4, gate_dir=tmp_path, scheme="split", arms_per_round=2,
        round_pulls=64)
    _check(reference, faulty)
    assert reference.extra["subset_restores"] == 0
    assert faulty.extra["subset_restores"] >= 1
    victim = nodes["subsets"].index(target)
    assert any(f.startswith(f"subset {victim}") for f in faulty.extra["worker_failures"])
    assert BEST_ARM in faulty.extra["leaders"]


def _attempt_log(log_dir: str):
    """The object task body wrapped to log each attempt: ``<index>.<pid>.start``
    (holding the node id) before planning, ``.done`` after. All nodes run on this machine, so the
    files are the attempt counter of every task. Built in a function so that
    cloudpickle ships it by value (this module is not importable there)."""
    from mabgrasp.distributed.objects import plan_object_task

    def logged(task):
        import ray

        base = os.path.join(log_dir, f"{task.index}.{os.getpid()}")
        with open(base + ".start", "w") as f:
            f.write(ray.get_runtime_context().get_node_id())
        out = plan_object_task(task)
        open(base + ".done", "w").close()
        return out

    return logged


def _attempts(log_dir) -> dict:
    """``{index: {pid: finished}}`` from the attempt log."""
    out: dict = {}
    for name in os.listdir(log_dir):
        index, pid, what = name.split(".")
        out.setdefault(int(index), {}).setdefault(int(pid), False)
        out[int(index)][int(pid)] |= what == "done"
    return out


def test_dataset_survives_losing_a_worker_node(cluster, kimia_dir, tmp_path):
    """Object-parallel planning: a worker node is killed while an object is being
    planned on it; every object still appears exactly once in the store, with
    the answer of a fault-free run, object by object.

    The task body logs its attempts (:func:`_attempt_log`), and a watcher kills
    the node of an attempt that has started and not finished: the test then
    checks that exactly that object was started again on another worker and
    that its stored answer came from there, so a ``plan_many`` without
    retries fails it (issue 26, item 7; checked by running it with
    ``TaskRunner._apply`` building its remote with ``max_retries=0``)."""
    import ray

    from mabgrasp.dataset.run import plan_many
    from mabgrasp.dataset.store import read_records
    from mabgrasp.dataset.tasks import PlanConfig
    from mabgrasp.distributed.tasks import DEFAULT_RETRIES, TaskRunner

    files = sorted(os.listdir(kimia_dir))[:12]
    paths = [str(kimia_dir / f) for f in files]
    cfg = PlanConfig(n_grasps=60, max_pulls=3000, grid_size=24, seed=9)
    ref_store, faulty_store = tmp_path / "ref.jsonl", tmp_path / "faulty.jsonl"
    list(plan_many(paths, cfg, store=ref_store))
    log_dir = tmp_path / "attempts"
    log_dir.mkdir()

    class LoggedRunner(TaskRunner):
        def imap_unordered(self, fn, units):
            return super().imap_unordered(_attempt_log(str(log_dir)), units)

    killed: list = []

    def kill_a_node_mid_plan():
        deadline = time.monotonic() + 120
        while not killed and time.monotonic() < deadline:
            for index, pids in _attempts(log_dir).items():
                running = [pid for pid, done in pids.items() if not done]
                if index >= 2 and running:
                    pid = running[0]
                    with open(log_dir / f"{index}.{pid}.start") as f:
                        node_id = f.read()
                    if not node_id:
                        continue  # written but not yet flushed: next poll
                    killed.append((index, pid, node_id))
                    os.kill(pid, signal.SIGKILL)
                    cluster.remove_node(_node(cluster, node_id), allow_graceful=False)
                    return
            time.sleep(0.005)

    watcher = threading.Thread(target=kill_a_node_mid_plan)
    watcher.start()
    with LoggedRunner(max_retries=DEFAULT_RETRIES) as runner:
        list(plan_many(paths, cfg, store=faulty_store, runner=runner))
    watcher.join()
    cluster.add_node(num_cpus=1, resources={"arms": 1})
    cluster.wait_for_nodes()
    assert killed, "no object was in flight on a worker node"
    index, pid, node = killed[0]
    attempts = _attempts(log_dir)
    # The lost attempt never finished, and the object was started again elsewhere.
    assert attempts[index][pid] is False
    again = [p for p in attempts[index] if p != pid]
    assert again and all(attempts[index][p] for p in again), attempts[index]
    assert sum(len(v) for v in attempts.values()) == len(paths) + 1, "one re-run only"
    ref = {r["path"]: r for r in read_records(ref_store)}
    faulty = list(read_records(faulty_store))
    assert sorted(r["path"] for r in faulty) == sorted(paths), "each object exactly once"
    assert all(r["status"] == "ok" for r in faulty), [r["error"] for r in faulty]
    [lost] = [r for r in faulty if r["path"] == paths[index]]
    assert lost["pid"] in again
    for r in faulty:
        a, b = r["result"], ref[r["path"]]["result"]
        for key in ("best_arm", "p_f", "ci_low", "ci_high", "pulls", "j1", "j2", "contacts"):
            assert a[key] == b[key], (r["path"], key)
    assert pid not in {r["pid"] for r in faulty}
    assert node not in {n["NodeID"] for n in ray.nodes() if n["Alive"]}
