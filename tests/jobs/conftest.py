"""One local Ray cluster for the job tests, and helpers to run the ``mabgrasp`` CLI.

The cluster is started through :func:`mabgrasp.jobs.cluster.start_cluster` (free
loopback ports, its own temp dir, its own token, a state file under pytest's tmp
dir, so the user's default state file is never touched) once for the module that
uses it, and stopped when it ends through :func:`stop_cluster`; teardown then
checks that none of its processes is left.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

KIMIA = Path(__file__).resolve().parents[2].parent / "shared/data/kimia99"
#: Seconds a CLI call may take (a submit --wait included).
CLI_TIMEOUT = 300.0
# Ray environment variables that would point the CLI and the client elsewhere.
_RAY_ENV = ("RAY_ADDRESS", "RAY_API_SERVER_ADDRESS", "RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH",
            "RAY_AUTH_MODE")


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _RAY_ENV}
    env.update(extra)
    return env


def _mabgrasp_command() -> list[str]:
    script = Path(sys.executable).with_name("mabgrasp")
    if script.exists():
        return [str(script)]
    found = shutil.which("mabgrasp")
    return [found] if found else [sys.executable, "-m", "mabgrasp.cli.main"]


def _run_cli(*args, env: dict[str, str] | None = None,
             timeout: float = CLI_TIMEOUT) -> subprocess.CompletedProcess:
    return subprocess.run([*_mabgrasp_command(), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env if env is not None else _clean_env())


@pytest.fixture(scope="session")
def clean_env():
    """``clean_env(**extra)``: this environment without Ray's address and token
    variables, plus ``extra``."""
    return _clean_env


@pytest.fixture(scope="session")
def run_cli():
    """``run_cli(*args, env=None)``: run ``mabgrasp ARGS...`` in a subprocess."""
    return _run_cli


@pytest.fixture(scope="session")
def error_lines():
    """The ``mabgrasp: error:`` lines of a stderr text."""

    def lines(stderr: str) -> list[str]:
        return [ln for ln in stderr.splitlines() if ln.startswith("mabgrasp: error:")]

    return lines


def _session_members(session_id: int) -> set[int]:
    """Live (non-zombie) pids in a Unix session, straight from /proc."""
    out = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            raw = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = raw[raw.rfind(")") + 2:].split()
        if int(fields[3]) == session_id and fields[0] not in ("Z", "X"):
            out.add(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return state[state.rfind(")") + 2:].split()[0] not in ("Z", "X")


@pytest.fixture(scope="session")
def kimia() -> Path:
    if not KIMIA.is_dir():
        pytest.fail(f"the Kimia-99 data is missing: expected it at {KIMIA}")
    return KIMIA


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A started cluster (:class:`ClusterInfo`) for the module that uses it
    (test_jobs_e2e.py alone): stopped when that module ends, not left idling
    beside the rest of the suite."""
    import mabgrasp
    from mabgrasp.jobs.cluster import start_cluster, stop_cluster

    if not Path("/proc").is_dir():
        pytest.skip("the local cluster needs /proc (Linux)")
    state_file = tmp_path_factory.mktemp("cluster") / "cluster.json"
    with pytest.MonkeyPatch.context() as mp:
        for key in _RAY_ENV:
            mp.delenv(key, raising=False)
        with ThreadPoolExecutor(max_workers=1) as pool:
            starting = pool.submit(start_cluster, num_cpus=2, state_file=state_file,
                                   object_store_memory=100 * 1024 * 1024, start_timeout=180)
            # Meanwhile compile and cache the planner's numba kernels, so that the
            # first job does not spend its time in the JIT.
            try:
                mabgrasp.plan("fish", n_grasps=20, max_pulls=100, seed=0)
            except BaseException:
                with contextlib.suppress(Exception):
                    stop_cluster(starting.result())
                raise
            info = starting.result()
        try:
            yield info
        finally:
            before = {r.pid for r in info.processes} | _session_members(info.session_id)
            report = stop_cluster(info)
            left = sorted(p for p in before | _session_members(info.session_id) if _alive(p))
            assert not left, f"cluster processes still running after stop: {left}"
            assert set(report.stopped) >= {r.pid for r in info.processes}
            assert not Path(info.temp_dir).exists(), "the cluster's temp dir was not removed"
            assert not state_file.exists(), "the state file still records a stopped cluster"


@pytest.fixture(scope="module")
def client(cluster):
    from mabgrasp.jobs import Client

    return Client(state_file=cluster.state_file)


@pytest.fixture
def cli_state(cluster) -> tuple[str, str]:
    """``--state-file PATH`` for CLI calls against the test cluster."""
    return ("--state-file", cluster.state_file)
