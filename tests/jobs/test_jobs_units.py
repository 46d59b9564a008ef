"""Job and cluster helpers that need no cluster: validation, state files, argument
handling, shape staging and log parsing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mabgrasp.errors import ClusterError, ConfigError, DatasetError, ShapeError
from mabgrasp.jobs.cluster import (
    STATE_VERSION,
    ClusterConfig,
    ClusterInfo,
    ProcessRecord,
    cluster_status,
    load_cluster,
    start_cluster,
    stop_cluster,
    write_state,
)
from mabgrasp.jobs.logs import _error_line, _result_json
from mabgrasp.jobs.request import PlanRequest, _locate_shape, _staged


def _info(state_file: Path, **kw) -> ClusterInfo:
    d = dict(address="127.0.0.1:1234", dashboard_url="http://127.0.0.1:1235",
             temp_dir="/tmp/x", session_dir="/tmp/x/session_1", token_file="/tmp/x/t",
             session_id=999_999_999, processes=(ProcessRecord(1, 2, "raylet"),), num_cpus=2,
             ports={"port": 1234}, started_at="2026-01-01T00:00:00+00:00",
             state_file=str(state_file))
    d.update(kw)
    return ClusterInfo(**d)


# --------------------------------------------------------------------------- config


@pytest.mark.parametrize("kwargs, match", [
    ({"num_cpus": 0}, "num_cpus"),
    ({"num_cpus": 1.5}, "num_cpus"),
    ({"port": 80}, "port"),
    ({"dashboard_port": 70000}, "dashboard_port"),
    ({"port": 20000, "dashboard_port": 20000}, "differ"),
    ({"temp_dir": "/tmp/" + "x" * 60}, "Unix socket"),
    ({"object_store_memory": 1000}, "object_store_memory"),
    ({"start_timeout": 0}, "start_timeout"),
])
def test_cluster_config_rejects(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        ClusterConfig(**kwargs)


@pytest.mark.parametrize("kwargs, match", [
    ({"policy": "best"}, "policy"),
    ({"grasps": 0}, "grasps"),
    ({"max_pulls": True}, "max_pulls"),
    ({"epsilon": 1.5}, "epsilon"),
    ({"seed": "1"}, "seed"),
    ({"extra_args": ("--grid", 50)}, "extra_args"),
    ({"shape": ""}, "shape"),
    ({"policy": "gittins", "policy_params": {"gama": 0.9}}, "unknown parameter gama"),
    ({"policy": "gittins", "policy_params": {"gamma": 2.0}}, "gamma must be"),
])
def test_plan_request_rejects(kwargs, match):
    args = {"shape": "fish", **kwargs}
    with pytest.raises(ConfigError, match=match):
        PlanRequest(**args)


def test_plan_request_argv():
    req = PlanRequest("fish", "gittins", grasps=50, max_pulls=70, epsilon=0.05, seed=9,
                      extra_args=("--grid", "30"))
    assert req.argv() == ["fish", "--policy", "gittins", "--grasps", "50", "--max-pulls", "70",
                          "--seed", "9", "--epsilon", "0.05", "--grid", "30"]


def test_plan_request_policy_params_reach_the_jobs_plan():
    """A job's ``mabgrasp plan`` resolves the request's policy parameters back
    unchanged, TOML strings and arrays included."""
    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.jobs.request import parse_plan_argv

    params = {"beta": 0.25, "recommend": "lcb", "max_tries": 3}
    req = PlanRequest("fish", "ttts-corr", policy_params=params)
    assert req.argv()[-6:] == ["--policy-param", "beta=0.25", "--policy-param", "max_tries=3",
                               "--policy-param", 'recommend="lcb"']
    cfg = resolve_args(parse_plan_argv(req.argv()))
    assert cfg.policy.name == "ttts-corr" and dict(cfg.policy.params) == params


# --------------------------------------------------------------------------- plan arguments


@pytest.mark.parametrize("argv, index", [
    (["fish"], 0),
    (["--seed", "3", "fish", "--grasps", "10"], 2),
    (["--plot", "fish", "fish"], 2),          # an option value equal to the shape
    (["--grid", "40", "--", "-odd.png"], 3),
])
def test_locate_shape(argv, index):
    args, at = _locate_shape(argv)
    assert at == index and argv[at] == args.shape


@pytest.mark.parametrize("argv", [[], ["fish", "--policy", "nope"], ["fish", "extra"]])
def test_locate_shape_rejects_bad_arguments(argv):
    with pytest.raises(ConfigError, match="plan arguments"):
        _locate_shape(argv)


# --------------------------------------------------------------------------- staging


def test_staged_builtin_and_unknown_need_no_working_dir():
    with _staged("fish") as (spec, wd, name):
        assert (spec, wd, name) == ("fish", None, "fish")
    with _staged("/on/the/cluster.png") as (spec, wd, _):
        assert (spec, wd) == ("/on/the/cluster.png", None)


def _image_bytes(ext: str = ".png") -> bytes:
    import cv2
    import numpy as np

    img = np.zeros((20, 20), np.uint8)
    img[5:15, 5:15] = 255
    return cv2.imencode(ext, img)[1].tobytes()


def test_staged_file_is_copied_and_removed(tmp_path):
    f = tmp_path / "shape one.png"
    f.write_bytes(_image_bytes())
    with _staged(str(f)) as (spec, wd, name):
        assert spec == "shape one.png" and name == "shape one.png"
        assert (Path(wd) / spec).read_bytes() == _image_bytes()
        assert os.listdir(wd) == ["shape one.png"]
    assert not Path(wd).exists()


def test_staged_file_named_like_a_builtin_stays_a_file(tmp_path):
    f = tmp_path / "fish"
    f.write_bytes(_image_bytes())
    with _staged(str(f)) as (spec, wd, _):
        assert spec == "./fish" and (Path(wd) / "fish").exists()


def test_staged_folder_ships_only_images(tmp_path):
    d = tmp_path / "set"
    d.mkdir()
    for n in ("b.png", "a.bmp", "readme.txt"):
        (d / n).write_bytes(_image_bytes(Path(n).suffix) if n != "readme.txt" else b"x")
    with _staged(str(d)) as (spec, wd, name):
        assert spec == "set" and name == "set"
        assert sorted(os.listdir(Path(wd) / "set")) == ["a.bmp", "b.png"]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DatasetError), _staged(str(empty)):
        pass


def test_staged_refuses_files_that_are_not_images(tmp_path):
    # A mistyped shape argument (here a token file) must never be uploaded.
    token = tmp_path / "auth_token"
    token.write_text("secret-token\n")
    with pytest.raises(ShapeError, match="cannot read an image"), _staged(str(token)):
        pytest.fail("staged a file that is not an image")
    d = tmp_path / "set"
    d.mkdir()
    (d / "a.png").write_bytes(_image_bytes())
    (d / "b.png").write_text("not a png")
    with pytest.raises(ShapeError, match="b.png"), _staged(str(d)):
        pytest.fail("staged a folder with a file that is not an image")


def test_job_command_does_not_depend_on_path():
    from mabgrasp.jobs.request import _job_command

    assert _job_command("http://127.0.0.1:8265") == [sys.executable, "-m", "mabgrasp"]
    assert _job_command("http://localhost:8265")[0] == sys.executable
    assert _job_command("http://10.0.0.5:8265") == ["python", "-m", "mabgrasp"]


# --------------------------------------------------------------------------- logs


def test_result_json_takes_the_last_plan_object():
    logs = "\n".join([
        "2026 INFO job_manager.py -- Runtime env is setting up.",
        '{"unrelated": 1}',
        '{"best_arm": 3, "p_f": 0.5}',
        "{not json",
        "trailing noise",
    ])
    assert _result_json(logs) == {"best_arm": 3, "p_f": 0.5}
    assert _result_json('{"results": []}') == {"results": []}
    assert _result_json("nothing here") is None


def test_error_line_prefers_mabgrasp_then_traceback_then_message():
    assert _error_line("x\nmabgrasp: error: bad shape\ny", "m") == "bad shape"
    tb = "Traceback (most recent call last):\n  File 'x'\nValueError: boom\n"
    assert _error_line(tb, "m") == "ValueError: boom"
    assert _error_line("", "Job failed\nmore") == "Job failed"
    assert _error_line("last words", "") == "last words"


# --------------------------------------------------------------------------- state file


def test_state_file_round_trip_is_atomic_and_private(tmp_path):
    path = tmp_path / "deep" / "cluster.json"
    info = _info(path)
    write_state(info, path)
    assert (path.stat().st_mode & 0o777) == 0o600
    assert os.listdir(path.parent) == ["cluster.json"]  # no temp file left behind
    back = load_cluster(path)
    assert back == info
    assert json.loads(path.read_text())["version"] == STATE_VERSION == 2


def test_load_cluster_missing_and_corrupt(tmp_path):
    assert load_cluster(tmp_path / "none.json") is None
    bad = tmp_path / "bad.json"
    bad.write_text("{half")
    with pytest.raises(ClusterError, match="not valid JSON"):
        load_cluster(bad)
    bad.write_text(json.dumps({"version": 99}))
    with pytest.raises(ClusterError, match="version"):
        load_cluster(bad)


def test_status_and_stop_without_a_cluster(tmp_path):
    with pytest.raises(ClusterError, match="no cluster recorded"):
        cluster_status(tmp_path / "none.json")
    with pytest.raises(ClusterError, match="no cluster recorded"):
        stop_cluster(tmp_path / "none.json")


def test_status_of_a_dead_record_is_down(tmp_path):
    path = tmp_path / "cluster.json"
    token = tmp_path / "token"
    token.write_text("abc")
    # Nothing listens on port 1 and session 999999999 has no processes.
    write_state(_info(path, dashboard_url="http://127.0.0.1:1", token_file=str(token)), path)
    st = cluster_status(path, timeout=2)
    assert not st.reachable and st.alive_processes == 0 and st.error


def test_cli_cluster_commands_without_a_cluster(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "mabgrasp.cli.main", *args],
                              capture_output=True, text=True, timeout=120)

    r = cli("cluster", "status", "--state-file", str(tmp_path / "none.json"))
    assert r.returncode == 2 and r.stderr.startswith("mabgrasp: error: no cluster recorded")
    r = cli("cluster", "stop", "--state-file", str(tmp_path / "none.json"))
    assert r.returncode == 2 and "no cluster recorded" in r.stderr
    r = cli("cluster", "start", "--num-cpus", "0")
    assert r.returncode == 2 and "--num-cpus" in r.stderr
    r = cli("submit", "--", "fish")
    assert r.returncode == 2 and "-- plan SHAPE" in r.stderr
    # Plan arguments are checked before any connection is tried.
    r = cli("submit", "--address", "http://127.0.0.1:1", "--", "plan", "fish", "--grasps", "0")
    assert r.returncode == 2 and "--grasps" in r.stderr and "cannot reach" not in r.stderr
    r = cli("submit", "--address", "http://127.0.0.1:1", "--", "plan", "fish", "--plot", "x.png")
    assert r.returncode == 2 and "--plot" in r.stderr


def test_stop_ends_job_drivers_but_not_bystanders(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"  # unique to this test
    base = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    common = {"start_new_session": True, "stdout": subprocess.DEVNULL,
              "stderr": subprocess.DEVNULL}
    # Looks like a driver of the cluster: Ray's job config and the GCS address.
    driver = subprocess.Popen(["sleep", "120"], **common,
                              env={**base, "RAY_ADDRESS": address,
                                   "RAY_JOB_CONFIG_JSON_ENV_VAR": "{}"})
    # A shell that merely exported the address is not part of the cluster.
    bystander = subprocess.Popen(["sleep", "120"], **common, env={**base, "RAY_ADDRESS": address})
    try:
        path = tmp_path / "cluster.json"
        info = _info(path, address=address, processes=(), temp_dir=str(tmp_path / "ray"),
                     token_file=str(tmp_path / "token"))
        write_state(info, path)
        report = stop_cluster(info, grace=3)
        assert report.stopped == (driver.pid,)
        assert driver.wait(timeout=5) is not None
        assert bystander.poll() is None
        assert not path.exists()
    finally:
        for p in (driver, bystander):
            p.kill()
            p.wait()


def _pids_mentioning(text: str) -> set[int]:
    out = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                if text.encode() in Path(f"/proc/{entry}/cmdline").read_bytes():
                    out.add(int(entry))
            except OSError:
                pass
    return out


@pytest.mark.ray
def test_failed_start_leaves_nothing_behind(tmp_path):
    import glob

    dirs, pids = set(glob.glob("/tmp/mabgrasp-ray-*")), _pids_mentioning("/tmp/mabgrasp-ray-")
    state = tmp_path / "state"
    # Too short for ray start to finish: the start fails half way through.
    with pytest.raises(ClusterError, match="did not finish within"):
        start_cluster(state_dir=state, start_timeout=2)
    assert set(glob.glob("/tmp/mabgrasp-ray-*")) <= dirs
    assert _pids_mentioning("/tmp/mabgrasp-ray-") <= pids
    assert not (state / "cluster.json").exists()


def test_a_ray_scheme_job_reserves_no_driver_cpu_by_default(tmp_path):
    """A job on a Ray scheme reserves no CPU for its driver (its actors reserve
    theirs), whether the scheme comes from --parallel or from its --config file."""
    from mabgrasp.jobs.request import parse_plan_argv, plan_scheme

    toml = tmp_path / "x.toml"
    toml.write_text('[execution]\nscheme = "batch"\n')
    assert plan_scheme(parse_plan_argv(["fish"])) == "serial"
    assert plan_scheme(parse_plan_argv(["fish", "--parallel", "split"])) == "split"
    assert plan_scheme(parse_plan_argv(["fish", "--config", str(toml)])) == "batch"
    assert plan_scheme(parse_plan_argv(["fish", "--config", str(toml), "--parallel",
                                        "none"])) == "serial"
