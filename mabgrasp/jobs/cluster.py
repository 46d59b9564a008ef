"""A single-node Ray cluster on this machine, bound to the loopback interface.

:func:`start_cluster` runs ``ray start --head`` with its own ``--temp-dir``, its
own ports and its own authentication token, and records what it started in a JSON
state file. :func:`stop_cluster` stops exactly that cluster, through the processes
it recorded, never with a machine-wide ``ray stop`` (which would take down every
other Ray instance on the machine too). :func:`cluster_status` says whether it is
up and what it holds.

Token authentication (Ray 2.61)
-------------------------------
Ray 2.61 runs with ``RAY_AUTH_MODE=token`` unless told otherwise, and
``ray start --head`` refuses to start when it finds no token in ``RAY_AUTH_TOKEN``,
the file named by ``RAY_AUTH_TOKEN_PATH`` or ``~/.ray/auth_token`` (it never makes
one). Every cluster started here gets a fresh random token in a ``0600`` file
inside its temp dir, and Ray's processes are pointed at it with
``RAY_AUTH_TOKEN_PATH``. Nothing in ``~/.ray`` is read or written, so other
clusters on the machine keep their own tokens. :class:`mabgrasp.jobs.Client` sends
the recorded token; plain Ray tools can use it with
``RAY_AUTH_TOKEN_PATH=<token_file>``.

Processes are found and signalled through psutil and ``os.getsid`` (no ``/proc``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from mabgrasp.errors import ClusterError, ConfigError, check_int

__all__ = [
    "ClusterConfig",
    "ClusterInfo",
    "ClusterStatus",
    "ProcessRecord",
    "StopReport",
    "cluster_status",
    "default_state_file",
    "load_cluster",
    "start_cluster",
    "stop_cluster",
    "write_state",
]

#: Version of the state-file layout; bumped when fields change meaning.
STATE_VERSION = 2
LOOPBACK = "127.0.0.1"
TOKEN_FILE_NAME = "mabgrasp_auth_token"
_TEMP_PREFIX = "mabgrasp-ray-"
START_LOG_NAME = "mabgrasp_ray_start.log"

# Unix socket paths are limited to 107 bytes, and Ray puts its sockets at
# <temp_dir>/session_<date>_<time>_<usec>_<pid>/sockets/plasma_store (64 bytes
# after the temp dir for a 7-digit pid).
_MAX_TEMP_DIR_CHARS = 42
# Ray's own minimum object store size (75 MiB).
_MIN_OBJECT_STORE_BYTES = 75 * 1024 * 1024
# Set by Ray's job supervisor in the environment of every job driver.
_DRIVER_ENV_MARK = "RAY_JOB_CONFIG_JSON_ENV_VAR"
# Ray's stop order: the raylet first (the agents fate-share with it), then the
# rest, then the GCS, which the others report to while they exit.
_STOP_STAGES = ("raylet", "other", "gcs_server")


def default_state_file() -> Path:
    """``$XDG_CACHE_HOME/mabgrasp/cluster.json``, or ``~/.cache/mabgrasp/cluster.json``.

    A relative ``XDG_CACHE_HOME`` is ignored, as the XDG base-directory
    specification requires (same rule as the Gittins-table cache).
    """
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "mabgrasp" / "cluster.json"


def _check_port(name: str, value: int | None) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer port, got {value!r}")
    if not 1024 <= value <= 65535:
        raise ConfigError(f"{name} must be in 1024..65535, got {value}")


@dataclass(frozen=True)
class ClusterConfig:
    """What :func:`start_cluster` starts.

    Attributes
    ----------
    num_cpus : int
        CPUs the node advertises (each plan job reserves one by default).
    port : int, optional
        GCS port; a free loopback port when omitted.
    dashboard_port : int, optional
        Dashboard and job-server port; a free loopback port when omitted.
    temp_dir : str, optional
        Ray's ``--temp-dir`` (logs, sockets, session files). A new directory under
        the system temp dir when omitted; it is then removed on stop.
    state_file : str, optional
        Where the cluster is recorded; :func:`default_state_file` when omitted.
    object_store_memory : int, optional
        Object store bytes; Ray's default (30 % of RAM) when omitted.
    start_timeout : float
        Seconds to wait for ``ray start`` and for the job server to answer.
    """

    num_cpus: int = 2
    port: int | None = None
    dashboard_port: int | None = None
    temp_dir: str | None = None
    state_file: str | None = None
    object_store_memory: int | None = None
    start_timeout: float = 120.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "num_cpus", check_int("num_cpus", self.num_cpus, 1))
        _check_port("port", self.port)
        _check_port("dashboard_port", self.dashboard_port)
        if self.port is not None and self.port == self.dashboard_port:
            raise ConfigError(f"port and dashboard_port must differ, both are {self.port}")
        if self.temp_dir is not None:
            temp = os.path.abspath(os.path.expanduser(self.temp_dir))
            if len(temp) > _MAX_TEMP_DIR_CHARS:
                raise ConfigError(
                    f"temp_dir {temp!r} is {len(temp)} characters; Ray's Unix socket paths "
                    f"under it need at most {_MAX_TEMP_DIR_CHARS}"
                )
        if self.object_store_memory is not None:
            m = self.object_store_memory
            if isinstance(m, bool) or not isinstance(m, int) or m < _MIN_OBJECT_STORE_BYTES:
                raise ConfigError(
                    f"object_store_memory must be an integer >= {_MIN_OBJECT_STORE_BYTES} "
                    f"bytes, got {m!r}"
                )
        t = self.start_timeout
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t <= 0:
            raise ConfigError(f"start_timeout must be a number > 0, got {t!r}")


@dataclass(frozen=True)
class ProcessRecord:
    """One process of the cluster, as found right after start.

    ``create_time`` (psutil's start time, seconds since the epoch) tells a
    recorded process from a later one that got the same pid.
    """

    pid: int
    create_time: float
    name: str


@dataclass(frozen=True)
class ClusterInfo:
    """A started cluster, as recorded in its state file.

    Attributes
    ----------
    address : str
        GCS address ``127.0.0.1:<port>`` (what ``ray.init(address=...)`` takes).
    dashboard_url : str
        ``http://127.0.0.1:<port>``: dashboard and job server.
    temp_dir, session_dir : str
        Ray's temp dir and this run's session dir inside it.
    token_file : str
        The cluster's authentication token (mode 0600).
    session_id : int
        Unix session of ``ray start``; Ray's daemons and workers stay in it.
    processes : tuple of ProcessRecord
    num_cpus : int
    ports : dict
        Ports chosen at start, by Ray flag name.
    started_at : str
        ISO 8601 UTC.
    owns_temp_dir : bool
        The temp dir was created by :func:`start_cluster` (removed on stop).
    state_file : str
        The file this record was read from or written to.
    """

    address: str
    dashboard_url: str
    temp_dir: str
    session_dir: str
    token_file: str
    session_id: int
    processes: tuple[ProcessRecord, ...]
    num_cpus: int
    ports: dict = field(default_factory=dict)
    started_at: str = ""
    owns_temp_dir: bool = False
    state_file: str = ""

    @property
    def gcs_port(self) -> int:
        return int(self.address.rsplit(":", 1)[1])

    def token(self) -> str:
        """The cluster's token, read from :attr:`token_file`.

        Raises
        ------
        ClusterError
            The file is missing or empty (the cluster was stopped or tampered with).
        """
        try:
            text = Path(self.token_file).read_text().strip()
        except OSError as exc:
            raise ClusterError(
                f"cannot read the cluster token {self.token_file}: {exc.strerror}"
            ) from None
        if not text:
            raise ClusterError(f"the cluster token file {self.token_file} is empty")
        return text

    def to_dict(self) -> dict:
        d = asdict(self)
        d["processes"] = [asdict(p) for p in self.processes]
        d["version"] = STATE_VERSION
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ClusterInfo:
        d = dict(d)
        version = d.pop("version", None)
        if version != STATE_VERSION:
            raise ClusterError(f"unsupported cluster state version {version!r}")
        try:
            procs = tuple(ProcessRecord(**p) for p in d.pop("processes"))
            return cls(**d, processes=procs)
        except (KeyError, TypeError) as exc:
            raise ClusterError(f"malformed cluster state: {exc}") from None


@dataclass(frozen=True)
class ClusterStatus:
    """What :func:`cluster_status` found.

    Attributes
    ----------
    reachable : bool
        The job server answered an authenticated request.
    nodes : int
        Alive nodes (0 when unreachable).
    cpus : float
        CPUs over the alive nodes.
    jobs : int
        Submitted jobs the job server knows of, in any state.
    alive_processes : int
        Processes of the cluster still running on this machine.
    dashboard_url, address : str
    error : str
        Why it is unreachable ("" when reachable).
    """

    reachable: bool
    nodes: int
    cpus: float
    jobs: int
    alive_processes: int
    dashboard_url: str
    address: str
    error: str = ""


@dataclass(frozen=True)
class StopReport:
    """What :func:`stop_cluster` did.

    Attributes
    ----------
    stopped : tuple of int
        Pids that were running and are gone now.
    forced : tuple of int
        Those of them that needed SIGKILL.
    """

    stopped: tuple[int, ...]
    forced: tuple[int, ...]


# --------------------------------------------------------------------------- state file


def write_state(info: ClusterInfo, path: str | os.PathLike[str] | None = None) -> Path:
    """Write ``info`` to ``path`` atomically (temp file, fsync, rename), mode 0600.

    Readers see either the old file or the complete new one, never half of it.
    """
    target = Path(path) if path is not None else Path(info.state_file or default_state_file())
    target.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(info.to_dict(), indent=2, sort_keys=True) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o600)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(target.parent)
    return target


def restrict_tree(path: str | os.PathLike[str]) -> None:
    """Make ``path`` and every directory under it 0700 (owner only).

    Ray makes its temp dir, session dir, ``sockets/``, ``logs/`` and
    ``runtime_resources/`` world-writable without a sticky bit (0777) so that
    several users can share ``/tmp/ray``; a cluster of one user needs none of
    that, and its temp dir holds the token file.
    """
    root = Path(path)
    with contextlib.suppress(OSError):
        os.chmod(root, 0o700)
    for dirpath, dirnames, _ in os.walk(root):
        for d in dirnames:
            p = Path(dirpath) / d
            with contextlib.suppress(OSError):
                if not p.is_symlink() and p.stat().st_mode & 0o077:
                    os.chmod(p, 0o700)


def _fsync_dir(path: Path) -> None:
    # Makes the rename itself durable; not every filesystem allows it.
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _write_secret(path: Path, text: str) -> None:
    """Create ``path`` with mode 0600 from the start, so the token is never readable."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def load_cluster(state_file: str | os.PathLike[str] | None = None) -> ClusterInfo | None:
    """The cluster recorded in ``state_file``, or None when there is no such file.

    Raises
    ------
    ClusterError
        The file exists but cannot be read or parsed.
    """
    path = Path(state_file) if state_file is not None else default_state_file()
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ClusterError(f"cannot read cluster state {path}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ClusterError(f"cluster state {path} is not valid JSON: {exc.msg}") from None
    if not isinstance(data, dict):
        raise ClusterError(f"cluster state {path} is not a JSON object")
    return dataclasses.replace(ClusterInfo.from_dict(data), state_file=str(path))


def _resolve(state: ClusterInfo | str | os.PathLike[str] | None) -> ClusterInfo:
    if isinstance(state, ClusterInfo):
        return state
    info = load_cluster(state)
    if info is None:
        where = Path(state) if state is not None else default_state_file()
        raise ClusterError(f"no cluster recorded in {where} (start one with: mabgrasp cluster "
                           "start)")
    return info


# --------------------------------------------------------------------------- processes


@dataclass(frozen=True)
class _Proc:
    pid: int
    name: str
    status: str
    ppid: int
    sid: int
    create_time: float


def _sid(pid: int) -> int:
    try:
        return os.getsid(pid)
    except OSError:
        return -1


def _from_psutil(p) -> _Proc | None:
    import psutil

    try:
        with p.oneshot():
            return _Proc(pid=p.pid, name=p.name(), status=p.status(), ppid=p.ppid(),
                         sid=_sid(p.pid), create_time=p.create_time())
    except (psutil.Error, OSError):
        return None


def _read_proc(pid: int) -> _Proc | None:
    import psutil

    try:
        return _from_psutil(psutil.Process(pid))
    except psutil.Error:
        return None


def _iter_procs() -> Iterator[_Proc]:
    import psutil

    for p in psutil.process_iter():
        q = _from_psutil(p)
        if q is not None:
            yield q


def _environ(pid: int) -> dict[str, str]:
    import psutil

    try:
        return dict(psutil.Process(pid).environ())
    except (psutil.Error, OSError):
        return {}


def _is_driver_of(pid: int, gcs_address: str) -> bool:
    # Ray's job supervisor gives each driver the job config and the GCS address;
    # a shell where someone merely exported RAY_ADDRESS lacks the former.
    env = _environ(pid)
    return _DRIVER_ENV_MARK in env and env.get("RAY_ADDRESS") == gcs_address


def _alive(p: _Proc) -> bool:
    # A zombie has exited; it only waits for its parent to reap it.
    return p.status not in ("zombie", "dead")


def _ancestors() -> set[int]:
    import psutil

    me = psutil.Process()
    try:
        return {me.pid} | {q.pid for q in me.parents()}
    except psutil.Error:
        return {me.pid}


def _same(recorded: float | None, now: float) -> bool:
    # create_time is a float of ~10 ms resolution (boot time + clock ticks).
    return recorded is not None and abs(recorded - now) < 0.05


def _cluster_procs(info: ClusterInfo) -> dict[int, _Proc]:
    """Live processes of the cluster, by pid.

    Ray's daemons and workers stay in the session of ``ray start``. Job drivers
    run in sessions of their own, and are recognised by the environment Ray's job
    supervisor gives them. Recorded pids count only while their start time
    matches, so a recycled pid is left alone. Nothing else is matched: not a
    ``tail -f`` of the logs, nor a shell that exported the cluster's address.
    """
    recorded = {r.pid: r.create_time for r in info.processes}
    mine = _ancestors()
    found: dict[int, _Proc] = {}
    for p in _iter_procs():
        if p.pid in mine or not _alive(p):
            continue
        if (
            p.sid == info.session_id
            or _same(recorded.get(p.pid), p.create_time)
            or _is_driver_of(p.pid, info.address)
        ):
            found[p.pid] = p
    return found


def _still_alive(procs: Iterable[_Proc]) -> list[_Proc]:
    out = []
    for p in procs:
        now = _read_proc(p.pid)
        if now is not None and _same(p.create_time, now.create_time) and _alive(now):
            out.append(p)
    return out


def _signal(procs: Iterable[_Proc], sig: int) -> None:
    for p in _still_alive(procs):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(p.pid, sig)


def _wait_gone(procs: list[_Proc], timeout: float) -> list[_Proc]:
    deadline = time.monotonic() + timeout
    alive = _still_alive(procs)
    while alive and time.monotonic() < deadline:
        time.sleep(0.05)
        alive = _still_alive(alive)
    return alive


def _terminate(procs: dict[int, _Proc], grace: float) -> tuple[set[int], set[int]]:
    """SIGTERM in Ray's stop order, SIGKILL what outlives ``grace``; (gone, forced)."""
    stages: dict[str, list[_Proc]] = {s: [] for s in _STOP_STAGES}
    for p in procs.values():
        stages[p.name if p.name in ("raylet", "gcs_server") else "other"].append(p)
    forced: set[int] = set()
    for stage in _STOP_STAGES:
        group = stages[stage]
        if not group:
            continue
        _signal(group, signal.SIGTERM)
        left = _wait_gone(group, grace / len(_STOP_STAGES))
        if left:
            forced.update(p.pid for p in left)
            _signal(left, signal.SIGKILL)
            _wait_gone(left, 5.0)
    return set(procs), forced


# --------------------------------------------------------------------------- start


def _free_ports(n: int, exclude: Iterable[int] = ()) -> list[int]:
    """``n`` distinct ports free on the loopback interface right now.

    The sockets stay open until all are picked, so the ports differ; Ray binds
    them a moment later, a small race that a failed start reports.
    """
    taken, socks, ports = set(exclude), [], []
    try:
        while len(ports) < n:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            socks.append(s)
            s.bind((LOOPBACK, 0))
            port = s.getsockname()[1]
            if port not in taken:
                taken.add(port)
                ports.append(port)
    finally:
        for s in socks:
            s.close()
    return ports


def _port_in_use(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((LOOPBACK, port))
        except OSError:
            return True
    return False


def _ray_env(token_file: Path) -> dict[str, str]:
    env = dict(os.environ)
    # RAY_AUTH_TOKEN would win over RAY_AUTH_TOKEN_PATH, and an inherited
    # RAY_ADDRESS would point Ray's own tools at some other cluster.
    for key in ("RAY_AUTH_TOKEN", "RAY_ADDRESS", "RAY_API_SERVER_ADDRESS"):
        env.pop(key, None)
    env["RAY_AUTH_MODE"] = "token"
    env["RAY_AUTH_TOKEN_PATH"] = str(token_file)
    # On Linux, Ray replaces --node-ip-address 127.0.0.1 by the machine's routable
    # address and its gRPC servers listen on all interfaces. This switch (Ray's
    # single-machine mode, the default on macOS and Windows) keeps every server on
    # 127.0.0.1; it also refuses worker nodes, which a local cluster has none of.
    env["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    return env


def _client_server_available() -> bool:
    # ray start starts the Ray Client server on port 10001 whenever grpc imports,
    # and rejects --ray-client-server-port when it does not.
    import importlib.util

    return importlib.util.find_spec("grpc") is not None


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if any(w in ln for w in ("Error", "error", "ERROR", "failed", "Failed", "abort")):
            return ln[:300]
    return lines[-1][:300] if lines else "no output"


def _wait_for_job_server(url: str, token: str, timeout: float) -> None:
    import requests

    headers = {"Authorization": f"Bearer {token}"}
    deadline = time.monotonic() + timeout
    last = "no answer"
    while time.monotonic() < deadline:
        try:
            r = requests.get(f"{url}/api/jobs/", headers=headers, timeout=5)
            if r.status_code == 200:
                return
            last = f"HTTP {r.status_code}"
        except requests.RequestException as exc:
            last = type(exc).__name__
        time.sleep(0.25)
    raise ClusterError(f"the job server at {url} did not come up within {timeout:.0f} s ({last})")


def _live_recorded(info: ClusterInfo) -> bool:
    try:
        return bool(_cluster_procs(info))
    except ClusterError:
        return False


def start_cluster(num_cpus: int = 2, port: int | None = None, dashboard_port: int | None = None,
                  temp_dir: str | os.PathLike[str] | None = None,
                  state_dir: str | os.PathLike[str] | None = None, *,
                  state_file: str | os.PathLike[str] | None = None,
                  object_store_memory: int | None = None,
                  start_timeout: float = 120.0) -> ClusterInfo:
    """Start a single-node Ray cluster on 127.0.0.1 and record it.

    Parameters
    ----------
    num_cpus : int
        CPUs the node advertises.
    port, dashboard_port : int, optional
        GCS and dashboard/job-server ports; free loopback ports when omitted.
    temp_dir : path-like, optional
        Ray's ``--temp-dir``; a fresh directory (removed on stop) when omitted.
        Give every cluster its own.
    state_dir : path-like, optional
        Directory for ``cluster.json``; the default state file's directory when
        omitted. Ignored when ``state_file`` is given.
    state_file : path-like, optional
        The state file itself.
    object_store_memory : int, optional
        Object store bytes (Ray's default when omitted).
    start_timeout : float
        Seconds to wait for Ray and its job server.

    Returns
    -------
    ClusterInfo
        Also written to the state file.

    Raises
    ------
    ClusterError
        A live cluster is already recorded in the state file, a requested port is
        taken, or ``ray start`` failed (the message has its last error line).
    ConfigError
        A parameter is out of range.
    """
    if state_file is None and state_dir is not None:
        state_file = Path(state_dir) / "cluster.json"
    cfg = ClusterConfig(
        num_cpus=num_cpus, port=port, dashboard_port=dashboard_port,
        temp_dir=None if temp_dir is None else os.fspath(temp_dir),
        state_file=None if state_file is None else os.fspath(state_file),
        object_store_memory=object_store_memory, start_timeout=start_timeout,
    )
    state_path = Path(cfg.state_file) if cfg.state_file else default_state_file()
    try:
        previous = load_cluster(state_path)
    except ClusterError:
        previous = None  # an unreadable record is replaced, not trusted
    if previous is not None and _live_recorded(previous):
        raise ClusterError(
            f"a cluster is already running for {state_path} at {previous.dashboard_url}; "
            "stop it first (mabgrasp cluster stop) or use another state file"
        )
    if previous is not None and previous.owns_temp_dir \
            and Path(previous.temp_dir).name.startswith(_TEMP_PREFIX):
        # A cluster that died without a stop leaves its temp dir behind.
        shutil.rmtree(previous.temp_dir, ignore_errors=True)
    for name, value in (("port", cfg.port), ("dashboard_port", cfg.dashboard_port)):
        if value is not None and _port_in_use(value):
            raise ClusterError(f"{name} {value} is already in use on {LOOPBACK}")

    owns_temp = cfg.temp_dir is None
    if owns_temp:
        base = tempfile.gettempdir()
        if len(base) > _MAX_TEMP_DIR_CHARS - 24:
            base = "/tmp"
        temp = Path(tempfile.mkdtemp(prefix=_TEMP_PREFIX, dir=base))
    else:
        temp = Path(os.path.abspath(os.path.expanduser(cfg.temp_dir)))
        temp.mkdir(parents=True, exist_ok=True)
        os.chmod(temp, 0o700)

    fixed = [p for p in (cfg.port, cfg.dashboard_port) if p is not None]
    extra = _free_ports(4, exclude=fixed)
    gcs_port = cfg.port if cfg.port is not None else extra[0]
    dash_port = cfg.dashboard_port if cfg.dashboard_port is not None else extra[1]
    # Ray's fixed defaults for these (52365, 10001) would collide between two
    # clusters on one machine.
    ports = {"port": gcs_port, "dashboard-port": dash_port,
             "dashboard-agent-listen-port": extra[2]}
    if _client_server_available():
        ports["ray-client-server-port"] = extra[3]

    token_file = temp / TOKEN_FILE_NAME
    token = secrets.token_hex(32)
    _write_secret(token_file, token)

    cmd = [
        # Same interpreter, hence the same Ray, as the client that will talk to it.
        sys.executable, "-m", "ray.scripts.scripts", "start", "--head",
        "--node-ip-address", LOOPBACK, "--dashboard-host", LOOPBACK,
        "--include-dashboard", "true", "--num-cpus", str(cfg.num_cpus),
        "--temp-dir", str(temp), "--disable-usage-stats",
    ]
    for flag, value in ports.items():
        cmd += [f"--{flag}", str(value)]
    if cfg.object_store_memory is not None:
        cmd += ["--object-store-memory", str(cfg.object_store_memory)]

    log_path = temp / START_LOG_NAME
    with open(log_path, "wb") as log:
        # A session of its own: Ray's daemons inherit it, which is how they are
        # found again, and a Ctrl-C in the caller's terminal does not reach them.
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=_ray_env(token_file),
                                start_new_session=True, cwd=str(temp))
    session_id = proc.pid
    placeholder = ClusterInfo(
        address=f"{LOOPBACK}:{gcs_port}", dashboard_url=f"http://{LOOPBACK}:{dash_port}",
        temp_dir=str(temp), session_dir="", token_file=str(token_file), session_id=session_id,
        processes=(), num_cpus=cfg.num_cpus, ports=ports, owns_temp_dir=owns_temp,
        state_file=str(state_path),
    )
    try:
        try:
            rc = proc.wait(timeout=cfg.start_timeout)
        except subprocess.TimeoutExpired:
            # The log goes with the temp dir, so its gist goes into the message.
            output = log_path.read_text(errors="replace")
            raise ClusterError(f"ray start did not finish within {cfg.start_timeout:g} s "
                               f"(last output: {_last_line(output)})") from None
        if rc != 0:
            output = log_path.read_text(errors="replace")
            raise ClusterError(f"ray start failed (exit {rc}): {_last_line(output)}")
        _wait_for_job_server(placeholder.dashboard_url, token, cfg.start_timeout)
        restrict_tree(temp)
        latest = temp / "session_latest"
        session_dir = str(latest.resolve()) if latest.exists() else ""
        procs = tuple(
            ProcessRecord(pid=p.pid, create_time=p.create_time, name=p.name)
            for p in sorted(_iter_procs(), key=lambda q: q.pid)
            if p.sid == session_id and _alive(p)
        )
        info = dataclasses.replace(
            placeholder, session_dir=session_dir, processes=procs,
            started_at=datetime.now(UTC).isoformat(timespec="seconds"),
        )
        write_state(info, state_path)
        return info
    except BaseException:
        # Leave nothing running or half-recorded behind a failed start.
        with contextlib.suppress(Exception):
            _terminate(_cluster_procs(placeholder), grace=3.0)
        if owns_temp:
            shutil.rmtree(temp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                token_file.unlink()
        raise


# --------------------------------------------------------------------------- status / stop


def cluster_status(state: ClusterInfo | str | os.PathLike[str] | None = None, *,
                   timeout: float = 5.0) -> ClusterStatus:
    """Whether the recorded cluster is up, and its nodes, CPUs and jobs.

    Parameters
    ----------
    state : ClusterInfo or path-like, optional
        The cluster, or its state file (default: :func:`default_state_file`).
    timeout : float
        Seconds per HTTP request.

    Returns
    -------
    ClusterStatus

    Raises
    ------
    ClusterError
        No cluster is recorded, or the state file is unreadable.
    """
    import requests

    info = _resolve(state)
    try:
        alive = len(_cluster_procs(info))
    except ClusterError:
        alive = 0

    def down(error: str) -> ClusterStatus:
        return ClusterStatus(False, 0, 0.0, 0, alive, info.dashboard_url, info.address, error)

    try:
        headers = {"Authorization": f"Bearer {info.token()}"}
    except ClusterError as exc:
        return down(str(exc))
    try:
        nodes_r = requests.get(f"{info.dashboard_url}/api/v0/nodes", headers=headers,
                               params={"detail": "false"}, timeout=timeout)
        jobs_r = requests.get(f"{info.dashboard_url}/api/jobs/", headers=headers,
                              timeout=timeout)
    except requests.RequestException as exc:
        return down(f"no answer from {info.dashboard_url} ({type(exc).__name__})")
    for r in (nodes_r, jobs_r):
        if r.status_code in (401, 403):
            return down(f"{info.dashboard_url} rejected the recorded token (HTTP "
                        f"{r.status_code}); another cluster may own the port now")
        if r.status_code != 200:
            return down(f"{r.url} answered HTTP {r.status_code}")
    try:
        nodes = nodes_r.json()["data"]["result"]["result"]
        jobs = [j for j in jobs_r.json() if j.get("submission_id")]
    except (ValueError, KeyError, TypeError):
        return down(f"unexpected answer from {info.dashboard_url}")
    live = [n for n in nodes if n.get("state") == "ALIVE"]
    cpus = float(sum((n.get("resources_total") or {}).get("CPU", 0.0) for n in live))
    return ClusterStatus(True, len(live), cpus, len(jobs), alive, info.dashboard_url,
                         info.address)


def stop_cluster(state: ClusterInfo | str | os.PathLike[str] | None = None, *,
                 grace: float = 10.0, remove_temp_dir: bool | None = None) -> StopReport:
    """Stop the recorded cluster, and only it, and check that it is gone.

    Its processes get SIGTERM in Ray's own order (raylet, the rest, GCS), and
    SIGKILL after ``grace`` seconds overall. The token file and the state file go
    with it; the temp dir too when :func:`start_cluster` created it.

    Parameters
    ----------
    state : ClusterInfo or path-like, optional
        The cluster, or its state file (default: :func:`default_state_file`).
    grace : float
        Seconds for a graceful exit before SIGKILL.
    remove_temp_dir : bool, optional
        Remove Ray's temp dir (logs included); default: when it was created by
        :func:`start_cluster`.

    Returns
    -------
    StopReport

    Raises
    ------
    ClusterError
        No cluster is recorded, or some of its processes survived SIGKILL.
    """
    if not math.isfinite(grace) or grace < 0:
        raise ConfigError(f"grace must be a number >= 0, got {grace!r}")
    info = _resolve(state)
    procs = _cluster_procs(info)
    gone, forced = _terminate(procs, grace)
    # Workers or drivers can appear while the raylet is going down; one more sweep.
    late = _cluster_procs(info)
    if late:
        more, more_forced = _terminate(late, 2.0)
        gone |= more
        forced |= more_forced
    survivors = _cluster_procs(info)
    if survivors:
        pids = ", ".join(str(p) for p in sorted(survivors))
        raise ClusterError(f"cluster processes still running after SIGKILL: {pids}")

    with contextlib.suppress(OSError):
        Path(info.token_file).unlink()
    remove = info.owns_temp_dir if remove_temp_dir is None else remove_temp_dir
    if remove:
        shutil.rmtree(info.temp_dir, ignore_errors=True)
    if info.state_file:
        # Only forget the cluster if the file still records this one.
        try:
            current = load_cluster(info.state_file)
        except ClusterError:
            current = None
        if current is not None and current.session_id == info.session_id \
                and current.address == info.address:
            with contextlib.suppress(OSError):
                Path(info.state_file).unlink()
    return StopReport(stopped=tuple(sorted(gone)), forced=tuple(sorted(forced)))
