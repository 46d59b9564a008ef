"""End to end: plans submitted as Ray jobs to a local cluster, by CLI and client.

Every job's chosen grasp must equal that of an in-process plan with the same
seed; failures must be clear one-line errors, and must not take the cluster down.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import mabgrasp
from mabgrasp.errors import AuthError, ClusterError, ConfigError, JobError, ShapeError
from mabgrasp.jobs import Client
from mabgrasp.jobs.cluster import cluster_status

pytestmark = pytest.mark.ray

#: Small budgets keep every job at a few seconds.
GRASPS = 200
PULLS = 2000
#: Generous: jobs queue for the two CPUs, and the machine may be busy.
JOB_TIMEOUT = 180.0


def _local(shape, seed: int, policy: str = "thompson"):
    return mabgrasp.plan(str(shape), policy=policy, n_grasps=GRASPS, max_pulls=PULLS, seed=seed)


def _same_choice(remote, local) -> None:
    assert remote.best_arm == local.best_arm
    assert remote.p_f == pytest.approx(local.p_f, abs=1e-12)
    assert (remote.ci_low, remote.ci_high) == pytest.approx(
        (local.ci_low, local.ci_high), abs=1e-12
    )
    assert remote.pulls == local.pulls
    assert remote.policy == local.policy and remote.seed == local.seed


def _submitted_id(stderr: str) -> str:
    ids = [w for ln in stderr.splitlines() if ln.startswith("submitted ") for w in ln.split()[1:]]
    assert ids, f"no job id on stderr: {stderr!r}"
    return ids[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening_addresses(pids: set[int]) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp*) of TCP sockets that ``pids`` listen on."""
    inodes = set()
    for pid in pids:
        fd_dir = Path(f"/proc/{pid}/fd")
        try:
            links = [os.readlink(fd_dir / fd) for fd in os.listdir(fd_dir)]
        except OSError:
            continue
        inodes |= {ln[8:-1] for ln in links if ln.startswith("socket:[")}
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for row in Path(table).read_text().splitlines()[1:]:
            f = row.split()
            if f[3] == "0A" and f[9] in inodes:  # 0A: LISTEN
                out.add(f[1].rsplit(":", 1)[0])
    return out


def test_cluster_is_up_on_loopback(cluster, cli_state, run_cli):
    st = cluster_status(cluster)
    assert st.reachable, st.error
    assert (st.nodes, st.cpus) == (1, 2.0)
    assert cluster.address.startswith("127.0.0.1:")
    assert cluster.dashboard_url.startswith("http://127.0.0.1:")
    # Every listening socket of the cluster is on 127.0.0.1 (IPv4, or IPv4-mapped IPv6).
    addresses = _listening_addresses({r.pid for r in cluster.processes})
    assert addresses, "found no listening sockets of the cluster"
    assert addresses <= {"0100007F", "0000000000000000FFFF00000100007F"}, addresses
    r = run_cli("cluster", "status", *cli_state)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("up: ") and "2 CPUs" in r.stdout


def test_cli_submit_ships_a_kimia_file(cluster, cli_state, kimia, run_cli):
    shape = kimia / "trainimage9_3.png"
    r = run_cli(
        "submit",
        *cli_state,
        "--wait",
        "--timeout",
        JOB_TIMEOUT,
        "--",
        "plan",
        shape,
        "--policy",
        "thompson",
        "--grasps",
        GRASPS,
        "--max-pulls",
        PULLS,
        "--seed",
        3,
    )
    assert r.returncode == 0, r.stderr
    job_id = _submitted_id(r.stderr)
    remote = json.loads(r.stdout.strip().splitlines()[-1])
    assert remote["shape"] == shape.name
    local = _local(shape, seed=3)
    assert remote["best_arm"] == local.best_arm
    assert remote["p_f"] == pytest.approx(local.p_f, abs=1e-12)

    # The same job through the other commands.
    r = run_cli("result", job_id, *cli_state)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == remote
    r = run_cli("jobs", *cli_state)
    assert r.returncode == 0, r.stderr
    row = next(ln for ln in r.stdout.splitlines() if ln.startswith(job_id))
    assert "SUCCEEDED" in row and shape.name in row


# Ray's log-tailing websocket passes aiohttp an ssl=None that aiohttp deprecates.
@pytest.mark.filterwarnings("ignore:ssl=None is deprecated:DeprecationWarning")
def _read_back(d: dict) -> dict:
    """What the client makes of a printed result, as a dict."""
    return mabgrasp.PlanResult.from_dict({k: v for k, v in d.items() if k != "shape"}).to_dict()


def test_client_builtin_shape_matches_local_plan(client):
    job = client.submit("fish", policy="thompson", grasps=GRASPS, max_pulls=PULLS, seed=1)
    assert job.id.startswith("raysubmit_")
    remote = job.result(timeout=JOB_TIMEOUT)
    assert isinstance(remote, mabgrasp.PlanResult)
    _same_choice(remote, _local("fish", seed=1))
    assert job.status() == "SUCCEEDED"
    assert any(r.id == job.id and r.shape == "fish" for r in client.jobs())
    streamed = "".join(job.follow_logs())  # an ended job: the whole log, then the end
    printed = json.loads([ln for ln in streamed.splitlines() if ln.startswith("{")][-1])
    assert printed["schema"] == 2 and printed["shape"] == "fish"
    assert _read_back(printed) == remote.to_dict()
    assert job.logs() in streamed


def test_a_config_file_travels_with_the_job(client, tmp_path):
    # The job reads its own copy: the local file is gone before the job runs,
    # and a remote cluster would never have had it.
    toml = tmp_path / "small.toml"
    toml.write_text("[problem]\nn_grasps = 60\n\n[stopping]\nmax_pulls = 700\n")
    job = client.submit_argv(["box", "--seed", "2", "--config", str(toml)])
    toml.unlink()
    remote = job.result(timeout=JOB_TIMEOUT)
    local = mabgrasp.plan("box", n_grasps=60, max_pulls=700, seed=2)
    assert remote.pulls == 700
    _same_choice(remote, local)
    # A bad file is refused at submission, before anything reaches the cluster.
    bad = tmp_path / "bad.toml"
    bad.write_text("[nonsense]\nx = 1\n")
    with pytest.raises(ConfigError, match="nonsense"):
        client.submit_argv(["box", "--config", str(bad)])


def test_outside_model_plans_as_a_job(client, toy_model_file):
    """The outside test model (``tests/plugins/mabgrasp_toy.py``, on the cluster's
    path through ``tests/conftest.py``) as a job: its file is shipped, the job plans
    it through the grasp-model contract alone, and the client reads the result back
    with the model's own grasp keys, with the policy's own parameter applied."""
    from mabgrasp.models.registry import build_model

    path = toy_model_file("ring", 60, 23, seed=4)
    job = client.submit(path, policy="ttts", max_pulls=PULLS, seed=5,
                        policy_params={"beta": 0.3})
    remote = job.result(timeout=JOB_TIMEOUT)
    model = build_model(path)
    local = mabgrasp.plan(model, "ttts", max_pulls=PULLS, seed=5, policy_params={"beta": 0.3})
    _same_choice(remote, local)
    assert remote.grasp == model.grasp(remote.best_arm) == local.grasp
    assert min(abs(remote.best_arm - 23), 60 - abs(remote.best_arm - 23)) <= 2
    # The parameter reached the job's policy: the default beta plans otherwise.
    default = mabgrasp.plan(model, "ttts", max_pulls=PULLS, seed=5)
    assert (default.p_f, default.ci_low) != (remote.p_f, remote.ci_low)
    assert any(r.id == job.id and r.shape == "ring.toy" for r in client.jobs())


def test_eight_jobs_at_once(client, kimia):
    specs = [
        ("fish", 0, "thompson"),
        ("star", 1, "thompson"),
        ("cross", 2, "uniform"),
        ("box", 3, "bayes-ucb"),
        ("ell", 4, "thompson"),
        ("triangle", 5, "gittins"),
        (str(kimia / "trainimage1_1.png"), 6, "thompson"),
        (str(kimia / "trainimage5_2.png"), 7, "ttts"),
    ]
    jobs = [
        client.submit(s, policy=p, grasps=GRASPS, max_pulls=PULLS, seed=seed)
        for s, seed, p in specs
    ]
    assert len({j.id for j in jobs}) == 8
    # The reference plans run here while the cluster works through its queue.
    local = [_local(shape, seed=seed, policy=policy) for shape, seed, policy in specs]
    deadline = time.monotonic() + 4 * JOB_TIMEOUT
    for job, expected in zip(jobs, local, strict=True):
        _same_choice(job.result(timeout=max(1.0, deadline - time.monotonic())), expected)
    assert [j.status() for j in jobs] == ["SUCCEEDED"] * 8


def test_cancel_a_long_job(client):
    job = client.submit("fish", grasps=1000, max_pulls=10**9, seed=0)
    deadline = time.monotonic() + JOB_TIMEOUT
    while job.status() != "RUNNING":
        assert time.monotonic() < deadline, f"job never started: {job.status()}"
        time.sleep(0.5)
    assert job.cancel() is True
    assert job.wait(timeout=60) == "STOPPED"
    with pytest.raises(JobError, match="stopped"):
        job.result(timeout=5)
    assert job.cancel() is False  # already ended


def test_batch_folder_is_one_job_with_a_result_per_shape(client, kimia, tmp_path):
    names = ["trainimage2_1.png", "trainimage3_4.png", "trainimage7_2.png"]
    folder = tmp_path / "three"
    folder.mkdir()
    for n in names:
        shutil.copy(kimia / n, folder / n)
    (folder / "notes.txt").write_text("not an image, not shipped")
    before = {r.id for r in client.jobs()}
    job = client.submit(folder, grasps=GRASPS, max_pulls=PULLS, seed=4)
    results = job.result(timeout=JOB_TIMEOUT)
    assert {r.id for r in client.jobs()} - before == {job.id}
    assert isinstance(results, list) and len(results) == 3
    assert [r.extra["shape"] for r in results] == names
    for name, remote in zip(names, results, strict=True):
        _same_choice(remote, _local(folder / name, seed=4))


def test_folder_job_runs_objects_as_cluster_tasks_like_local_plan_many(
    client, kimia, tmp_path, cli_state, run_cli
):
    """A folder job plans its objects as Ray tasks of the cluster it runs on; its
    results (an image with no object in it marked failed) equal a local plan_many's,
    object by object. (An undecodable file never leaves this machine: the client
    refuses the folder before uploading, tests/jobs/test_jobs_units.py.)"""
    folder = tmp_path / "mixed"
    folder.mkdir()
    names = ["trainimage2_1.png", "trainimage3_4.png", "trainimage5_2.png", "trainimage7_2.png"]
    for n in names:
        shutil.copy(kimia / n, folder / n)
    cv2.imwrite(str(folder / "empty.png"), np.zeros((64, 64), np.uint8))
    job = client.submit(folder, grasps=60, max_pulls=500, seed=6, extra_args=["--grid", "24"])
    results = job.result(timeout=JOB_TIMEOUT)
    logs = job.logs()
    assert "Started a local Ray instance" not in logs, "the job started a Ray of its own"
    assert "4 planned, 1 failed: empty.png: ShapeError" in logs
    assert [r.extra["shape"] for r in results] == ["empty.png", *names]
    bad, *good = results
    assert bad.stop_reason == "failed" and bad.best_arm == -1
    assert bad.extra["error_type"] == "ShapeError" and bad.extra["error"]
    local = {
        Path(o.task.path).name: o
        for o in mabgrasp.plan_many(folder, n_grasps=60, max_pulls=500, seed=6, grid_size=24)
    }
    assert not local["empty.png"].ok
    for remote in good:
        ref = local[remote.extra["shape"]].result
        assert (remote.best_arm, remote.p_f, remote.ci_low, remote.ci_high, remote.pulls) == (
            ref["best_arm"],
            ref["p_f"],
            ref["ci_low"],
            ref["ci_high"],
            ref["pulls"],
        )
        assert remote.grasp == {k: ref[k] for k in ("j1", "j2", "contacts")}
    r = run_cli("result", job.id, *cli_state)
    assert r.returncode == 0
    items = json.loads(r.stdout)["results"]
    assert len(items) == 5 and items[0]["error_type"] == "ShapeError"


def _box_ply(path: Path) -> Path:
    import trimesh

    trimesh.creation.box(extents=(0.04, 0.05, 0.07)).export(path)
    return path


#: A mesh job's own settings: a coarse SDF grid keeps it at seconds.
MESH_GRID = 40


def test_client_submits_a_mesh_and_reads_back_its_3d_grasp(client, tmp_path):
    """A mesh file travels with its job like an image, and the client reads the
    3D result back: the same choice and the same pose, quaternion, contacts and
    normals (metres, mesh frame) as an in-process plan with the same seed."""
    path = _box_ply(tmp_path / "box.ply")
    job = client.submit(
        path, grasps=60, max_pulls=400, seed=2, extra_args=["--mesh-grid", str(MESH_GRID)]
    )
    remote = job.result(timeout=3 * JOB_TIMEOUT)
    local = mabgrasp.plan(str(path), n_grasps=60, max_pulls=400, seed=2, grid=MESH_GRID)
    _same_choice(remote, local)
    g = remote.grasp
    assert g is not None and g["frame"] == "mesh" and g["unit"] == "m"
    assert g == local.grasp  # JSON keeps every float exactly
    rot = np.asarray(g["rotation"])
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)
    w, x, y, z = g["quaternion"]  # [w, x, y, z]: its first column is the closing axis
    axis = [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)]
    np.testing.assert_allclose(axis, rot[:, 0], atol=1e-9)
    assert np.asarray(g["contacts"]).shape == (2, 3) == np.asarray(g["normals"]).shape
    assert any(r.id == job.id and r.shape == "box.ply" for r in client.jobs())


def test_cli_submits_a_mesh_file_and_prints_its_pose(cluster, cli_state, tmp_path, run_cli):
    path = _box_ply(tmp_path / "box.ply")
    r = run_cli(
        "submit",
        *cli_state,
        "--wait",
        "--timeout",
        3 * JOB_TIMEOUT,
        "--",
        "plan",
        path,
        "--grasps",
        60,
        "--max-pulls",
        400,
        "--seed",
        2,
        "--mesh-grid",
        MESH_GRID,
    )
    assert r.returncode == 0, r.stderr
    remote = json.loads(r.stdout.strip().splitlines()[-1])
    assert remote["shape"] == "box.ply" and remote["frame"] == "mesh"
    local = mabgrasp.plan(str(path), n_grasps=60, max_pulls=400, seed=2, grid=MESH_GRID)
    assert remote["best_arm"] == local.best_arm
    assert remote["quaternion"] == local.grasp["quaternion"]
    r = run_cli("result", _submitted_id(r.stderr), *cli_state)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == remote


def test_a_folder_job_mixing_a_mesh_and_images_matches_local_plan_many(client, kimia, tmp_path):
    from mabgrasp.config.resolve import resolve
    from mabgrasp.dataset.tasks import PlanConfig

    folder = tmp_path / "mixed"
    folder.mkdir()
    names = ["trainimage2_1.png", "trainimage7_2.png"]
    for n in names:
        shutil.copy(kimia / n, folder / n)
    _box_ply(folder / "box.ply")
    job = client.submit(
        folder,
        grasps=60,
        max_pulls=500,
        seed=6,
        extra_args=["--grid", "24", "--mesh-grid", str(MESH_GRID)],
    )
    results = job.result(timeout=3 * JOB_TIMEOUT)
    # Images first, then meshes (the registry's order), as a local folder plan.
    assert [r.extra["shape"] for r in results] == [*names, "box.ply"]
    cfg = PlanConfig.from_resolved(
        resolve(
            "stated",
            overrides={
                "problem": {"n_grasps": 60, "seed": 6, "grid_size": 24},
                "stopping": {"max_pulls": 500},
                "mesh": {"grid": MESH_GRID},
            },
        )
    )
    local = {Path(o.task.path).name: o.result for o in mabgrasp.plan_many(folder, cfg)}
    for remote in results:
        ref = local[remote.extra["shape"]]
        assert (remote.best_arm, remote.p_f, remote.pulls) == (
            ref["best_arm"],
            ref["p_f"],
            ref["pulls"],
        )
    mesh = results[-1].grasp
    assert mesh is not None and mesh == {k: local["box.ply"][k] for k in mesh}
    assert len(mesh["quaternion"]) == 4 and "j1" not in mesh
    assert results[0].grasp is not None and set(results[0].grasp) == {"j1", "j2", "contacts"}


def test_bad_shape_is_refused_before_it_reaches_the_cluster(
    client, cluster, cli_state, tmp_path, run_cli, error_lines
):
    # A path that exists nowhere, here or built in, is refused before submitting:
    # no job is made, and the cluster answers as before.
    jobs_before = len(client.jobs())
    r = run_cli(
        "submit",
        *cli_state,
        "--wait",
        "--timeout",
        JOB_TIMEOUT,
        "--",
        "plan",
        "/no/such/shape.png",
        "--grasps",
        GRASPS,
        "--max-pulls",
        PULLS,
    )
    assert r.returncode == 2
    assert "nor a built-in shape" in r.stderr and "Traceback" not in r.stderr
    assert len(error_lines(r.stderr)) == 1
    assert len(client.jobs()) == jobs_before
    r = run_cli("jobs", *cli_state)
    assert r.returncode == 0

    # A local file that is not an image is refused before anything is uploaded.
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"definitely not a PNG")
    jobs_before = len(client.jobs())
    with pytest.raises(ShapeError, match="cannot read an image"):
        client.submit(bad, grasps=GRASPS, max_pulls=PULLS)
    assert len(client.jobs()) == jobs_before

    # The cluster is still there and still plans.
    st = cluster_status(cluster)
    assert st.reachable and st.nodes == 1
    remote = client.submit("disc", grasps=GRASPS, max_pulls=PULLS, seed=5).result(
        timeout=JOB_TIMEOUT
    )
    _same_choice(remote, _local("disc", seed=5))


def test_unknown_job_id(client, cli_state, run_cli, error_lines):
    with pytest.raises(JobError, match="no job 'raysubmit_doesnotexist'"):
        client.job("raysubmit_doesnotexist")
    expected = [
        f"mabgrasp: error: no job 'raysubmit_doesnotexist' on the cluster at {client.address}"
    ]
    for cmd in ("status", "cancel"):
        r = run_cli(cmd, "raysubmit_doesnotexist", *cli_state)
        assert r.returncode == 2, (cmd, r.stderr)
        assert error_lines(r.stderr) == expected, (cmd, r.stderr)


def test_unreachable_address(cluster, run_cli, error_lines):
    url = f"http://127.0.0.1:{_free_port()}"
    with pytest.raises(ClusterError, match="cannot reach a Ray job server"):
        Client(url, timeout=5)
    r = run_cli("jobs", "--address", url, "--state-file", cluster.state_file)
    assert r.returncode == 2
    assert len(error_lines(r.stderr)) == 1 and "cannot reach" in r.stderr
    assert "Traceback" not in r.stderr


def test_token_auth_is_enforced(cluster, tmp_path, run_cli, error_lines, clean_env):
    url = cluster.dashboard_url
    with pytest.raises(AuthError, match="rejected the authentication token"):
        Client(url, token="0" * 64)
    assert Client(url, token=cluster.token()).jobs() is not None

    # Without the state file the CLI falls back to Ray's own token sources.
    nowhere = tmp_path / "no-state.json"
    r = run_cli(
        "jobs", "--address", url, "--state-file", nowhere, env=clean_env(RAY_AUTH_TOKEN="f" * 64)
    )
    assert r.returncode == 2 and "rejected the authentication token" in r.stderr
    assert len(error_lines(r.stderr)) == 1
    # No token anywhere (a HOME without ~/.ray/auth_token): refused as well.
    r = run_cli(
        "jobs", "--address", url, "--state-file", nowhere, env=clean_env(HOME=str(tmp_path))
    )
    assert r.returncode == 2 and "needs an authentication token" in r.stderr
    # Ray's own token variable with the right token works.
    r = run_cli(
        "jobs",
        "--address",
        url,
        "--state-file",
        nowhere,
        env=clean_env(RAY_AUTH_TOKEN_PATH=cluster.token_file),
    )
    assert r.returncode == 0, r.stderr


def test_client_refuses_bad_plan_arguments(client):
    with pytest.raises(ConfigError, match="--plot"):
        client.submit("fish", extra_args=["--plot", "out.png"])
    with pytest.raises(ConfigError, match="plan arguments"):
        client.submit_argv(["fish", "--policy", "nope"])
    with pytest.raises(ConfigError, match="num_cpus"):
        client.submit("fish", num_cpus=-1)


def test_cluster_dirs_are_private(cluster):
    # The cluster's dir holds the token and Ray's temp dir; Ray makes its own
    # dirs 0777 (sockets/, runtime_resources/, logs/, session dirs), also while
    # jobs run, so the private parent is what keeps other users out.
    temp = Path(cluster.temp_dir)
    st = os.stat(temp)
    assert st.st_mode & 0o777 == 0o700 and st.st_uid == os.getuid()
    assert Path(cluster.token_file).parent == temp
    assert (os.stat(cluster.token_file).st_mode & 0o777) == 0o600
    session = Path(cluster.session_dir)
    assert temp in session.parents
    assert (session / "sockets").is_dir()
