"""The local cluster's records: its configuration, the JSON state file, the
0600 token file in a 0700 directory, and what status and stop report."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

from mabgrasp.errors import ClusterError, ConfigError, check_int

#: Version of the state-file layout; bumped when fields change meaning.
STATE_VERSION = 2
LOOPBACK = "127.0.0.1"
TOKEN_FILE_NAME = "mabgrasp_auth_token"
_TEMP_PREFIX = "mabgrasp-ray-"
START_LOG_NAME = "mabgrasp_ray_start.log"

# Unix socket paths are limited to 107 bytes, and Ray puts its sockets at
# <temp_dir>/session_<date>_<time>_<usec>_<pid>/sockets/plasma_store (64 bytes
# after the temp dir for a 7-digit pid).
_MAX_TEMP_DIR_CHARS = 40
# Ray's own temp dir inside ours: Ray makes its directories 0777 (for a shared
# /tmp/ray) whenever it creates them, also after start; inside our 0700 dir no
# one else can reach them, whatever their modes.
_RAY_SUBDIR = "r"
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
        The cluster's private (0700) directory: the token file, the start log and
        Ray's ``--temp-dir`` (``<temp_dir>/r``: logs, sockets, session files). A new
        directory under the system temp dir when omitted; it is then removed on stop.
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
        The cluster's private dir (Ray's temp dir is its ``r/``) and this run's
        session dir.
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
