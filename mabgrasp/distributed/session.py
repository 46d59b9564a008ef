"""Connecting to Ray: start a local instance in this process, or join a cluster.

:func:`connect` returns a :class:`RaySession` that knows whether it started Ray,
so :meth:`RaySession.shutdown` stops only what this process started and never
touches a cluster it merely joined (and never runs ``ray stop``, which would take
down every Ray instance on the machine).

An address is probed with a plain TCP connection before :func:`ray.init` is
called: ``ray.init`` on an address where nothing listens retries for a long time,
while the probe fails within ``connect_timeout_s`` with a one-line
:class:`~mabgrasp.errors.ClusterError` and leaves nothing running.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass

from mabgrasp.errors import AuthError, ClusterError, ConfigError, check_int, one_line

__all__ = ["RaySession", "connect", "parse_address", "probe_address", "ray_session"]

#: Addresses that ``ray.init`` resolves itself (no host:port to probe).
_SPECIAL = ("auto", "local")
_MAX_MESSAGE = 200


def _one_line(text: object) -> str:
    return one_line(text, _MAX_MESSAGE)


@dataclass(frozen=True)
class RaySession:
    """A Ray connection made by :func:`connect`.

    Attributes
    ----------
    started : bool
        True when this call started Ray (a local in-process instance, or a
        ``ray.init`` that joined ``address``); only then does :meth:`shutdown`
        call ``ray.shutdown()``.
    address : str or None
        The address joined, None for a local instance or a reused connection.
    startup_s : float
        Seconds spent in ``ray.init`` (0 when an existing connection was reused).
    reused : bool
        Ray was already initialised in this process and was left as it was.
    """

    started: bool
    address: str | None
    startup_s: float
    reused: bool = False
    private_dir: str | None = None

    def shutdown(self) -> None:
        """Disconnect if this session connected; a reused connection is kept.
        A local instance's private temp dir goes with it."""
        import shutil

        import ray

        if self.started and ray.is_initialized():
            ray.shutdown()
        if self.started and self.private_dir:
            shutil.rmtree(self.private_dir, ignore_errors=True)


def parse_address(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``host:port`` or ``ray://host:port`` address.

    Returns None for ``"auto"`` and ``"local"``, which Ray resolves itself.

    Raises
    ------
    ConfigError
        The address is empty or has no valid port.
    """
    if not isinstance(address, str) or not address.strip():
        raise ConfigError(f"address must be a non-empty string, got {address!r}")
    text = address.strip()
    if text in _SPECIAL:
        return None
    for scheme in ("ray://", "http://", "https://"):
        if text.startswith(scheme):
            text = text[len(scheme):]
            break
    text = text.rstrip("/")
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ConfigError(f"address must look like host:port, got {address!r}")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"address must look like host:port, got {address!r}") from None
    if not 0 < port < 65536:
        raise ConfigError(f"address port must be in 1..65535, got {address!r}")
    return host, port


def probe_address(address: str, timeout_s: float = 3.0) -> None:
    """Raise :class:`ClusterError` unless something accepts TCP at ``address``.

    Parameters
    ----------
    address : str
        ``host:port`` or ``ray://host:port``; ``auto``/``local`` are not probed.
    timeout_s : float
        Connect timeout.
    """
    hp = parse_address(address)
    if hp is None:
        return
    host, port = hp
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ClusterError(
            f"cannot reach a Ray cluster at {address}: {_one_line(reason)}"
        ) from None


def _check_same_cluster(address: str) -> None:
    """Raise ClusterError if this process is connected to a different cluster."""
    import ray

    hp = parse_address(address)
    if hp is None or address.startswith("ray://"):
        return
    try:
        current = ray.get_runtime_context().gcs_address
    except Exception:
        return
    host, port = hp
    cur_host, _, cur_port = str(current).rpartition(":")
    try:
        same_host = socket.gethostbyname(host) == socket.gethostbyname(cur_host)
    except OSError:
        same_host = host == cur_host
    if not (same_host and str(port) == cur_port):
        raise ClusterError(f"this process is already connected to the Ray cluster at {current}; "
                           f"cannot also join {address}")


#: Ray's switch for its single-machine mode (the default on macOS and Windows).
_SINGLE_MACHINE_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
LOOPBACK = "127.0.0.1"


@contextlib.contextmanager
def _loopback_only() -> Iterator[None]:
    """While a local Ray starts: keep every server it spawns on 127.0.0.1.

    On Linux Ray replaces a node IP of 127.0.0.1 by the machine's routable
    address, and its GCS, raylet, workers and agents then listen on every
    interface. Its single-machine mode keeps them on loopback; Ray reads the
    switch once at import in this process (``ray_constants``) and from the
    environment in the daemons it spawns. Both are set for the ``ray.init`` call
    only and restored afterwards (the daemons keep their copy), so the caller's
    process environment is left as it was.
    """
    from ray._private import ray_constants

    old_env = os.environ.get(_SINGLE_MACHINE_ENV)
    old_const = ray_constants.ENABLE_RAY_CLUSTER
    os.environ[_SINGLE_MACHINE_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = old_const
        if old_env is None:
            os.environ.pop(_SINGLE_MACHINE_ENV, None)
        else:
            os.environ[_SINGLE_MACHINE_ENV] = old_env


def connect(address: str | None = None, *, num_cpus: int | None = None,
            connect_timeout_s: float = 3.0, log_to_driver: bool = False) -> RaySession:
    """Start a local Ray instance in this process, or join ``address``.

    When Ray is already initialised in this process (a caller's own ``ray.init``
    or an enclosing :func:`ray_session`), that connection is reused and left
    running; an ``address`` must then name the same cluster.

    Parameters
    ----------
    address : str, optional
        A cluster to join (``host:port``, ``ray://host:port`` or ``auto``). None
        (or ``"local"``) starts a new local instance with ``address="local"``,
        which never attaches to another user's cluster on this machine, and
        whose processes all listen on 127.0.0.1 only.
    num_cpus : int, optional
        CPUs of a local instance (default: this machine's).
    connect_timeout_s : float
        TCP probe timeout for ``address``.
    log_to_driver : bool
        Forward the actors' stdout/stderr to this process.

    Returns
    -------
    RaySession

    Raises
    ------
    ClusterError
        ``address`` is unreachable or ``ray.init`` failed; nothing is left running.
    AuthError
        The cluster refused our authentication token.
    """
    import ray

    if num_cpus is not None:
        num_cpus = check_int("num_cpus", num_cpus, 1)
    if not (math.isfinite(connect_timeout_s) and connect_timeout_s > 0):
        raise ConfigError(f"connect_timeout_s must be > 0, got {connect_timeout_s!r}")
    local = address is None or str(address).strip() == "local"
    if not local:
        probe_address(address, connect_timeout_s)
    if ray.is_initialized():
        if not local:
            _check_same_cluster(str(address).strip())
        return RaySession(started=False, address=None, startup_s=0.0, reused=True)
    # Ray's INFO lines ("Started a local Ray instance", "Connected to Ray cluster")
    # are not mabgrasp's output: its loggers log warnings and errors only.
    kwargs: dict = {"include_dashboard": False, "log_to_driver": log_to_driver,
                    "logging_level": logging.WARNING}
    private = None
    if local:
        # Ray's temp dir inside a 0700 dir of ours: Ray makes its own dirs
        # (sockets/, runtime_resources/, ...) 0777 whenever it creates them.
        import tempfile

        parent = "/tmp" if os.path.isdir("/tmp") else tempfile.gettempdir()
        # A run killed with -9 never removed its dir: the dirs of gone runs go now.
        clean_stale_dirs(parent)
        private = tempfile.mkdtemp(prefix=PRIVATE_PREFIX, dir=parent)
        _write_owner(private)
        kwargs.update(address="local", num_cpus=int(num_cpus or os.cpu_count() or 1),
                      _node_ip_address=LOOPBACK, _temp_dir=os.path.join(private, "r"))
    else:
        kwargs.update(address=str(address).strip())
    t0 = time.perf_counter()
    try:
        with _loopback_only() if local else contextlib.nullcontext():
            ray.init(**kwargs)
    except Exception as exc:
        # Whatever Ray raised (timeouts, version or auth mismatch, ...) becomes
        # one ClusterError line, with Ray torn down again.
        with contextlib.suppress(Exception):
            if ray.is_initialized():
                ray.shutdown()
        if private:
            import shutil

            shutil.rmtree(private, ignore_errors=True)
        where = "start a local Ray instance" if local else f"join the Ray cluster at {address}"
        msg = f"cannot {where}: {type(exc).__name__}: {_one_line(exc)}"
        auth = getattr(ray.exceptions, "AuthenticationError", None)
        if auth is not None and isinstance(exc, auth):
            raise AuthError(msg) from None
        raise ClusterError(msg) from None
    if local:
        _restrict_session_dir()
    return RaySession(started=True, address=None if local else str(address).strip(),
                      startup_s=time.perf_counter() - t0, private_dir=private)


#: Prefix of the private temp dir of a local Ray instance started by :func:`connect`.
PRIVATE_PREFIX = "mabgrasp-ray-"
#: File in that dir naming the process that owns it: ``"<pid> <start time>"``.
_OWNER = "owner"


def _start_time(pid: int) -> str:
    """The start time of process ``pid`` in clock ticks since boot ("" if unknown):
    with the pid it names one process, as a pid alone does not (pids are reused)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read().decode(errors="replace")
    except OSError:
        return ""
    # Field 22; the command name (field 2) may hold spaces and parentheses.
    return stat.rpartition(")")[2].split()[19]


def _write_owner(private: str) -> None:
    pid = os.getpid()
    with contextlib.suppress(OSError), open(os.path.join(private, _OWNER), "w") as f:
        f.write(f"{pid} {_start_time(pid)}\n")


def _alive(pid: int, start: str) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not start or _start_time(pid) in ("", start)


def _in_use(path: str) -> bool:
    """Some process has ``path`` on its command line (Ray's daemons name their
    temp dir there)."""
    needle = path.encode()
    try:
        pids = [d for d in os.listdir("/proc") if d.isdigit()]
    except OSError:
        return True  # no /proc: cannot tell, keep the dir
    for pid in pids:
        with contextlib.suppress(OSError), open(f"/proc/{pid}/cmdline", "rb") as f:
            if needle in f.read():
                return True
    return False


def clean_stale_dirs(parent: str = "/tmp", *, min_age_s: float = 60.0) -> list[str]:
    """Remove the private Ray temp dirs (``mabgrasp-ray-*`` in ``parent``) of runs
    that are gone, and return them.

    A dir is gone when the process its ``owner`` file names has ended; a dir
    without that file (an older mabgrasp's) when it is older than ``min_age_s``
    and no process names it on its command line. Only this user's dirs are
    looked at; the dir of a ``mabgrasp cluster start`` cluster (it holds the
    cluster's token file) is ``mabgrasp cluster stop``'s to remove.
    """
    import shutil

    from mabgrasp.jobs.state import TOKEN_FILE_NAME

    removed = []
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return removed
    now = time.time()
    for e in entries:
        if not e.name.startswith(PRIVATE_PREFIX):
            continue
        try:
            st = e.stat(follow_symlinks=False)
        except OSError:
            continue
        if not e.is_dir(follow_symlinks=False) or st.st_uid != os.getuid():
            continue
        if os.path.exists(os.path.join(e.path, TOKEN_FILE_NAME)):
            continue
        try:
            with open(os.path.join(e.path, _OWNER)) as f:
                pid_text, _, start = f.read().strip().partition(" ")
            stale = not _alive(int(pid_text), start.strip())
        except (OSError, ValueError):
            stale = now - st.st_mtime > min_age_s and not _in_use(e.path)
        if stale:
            shutil.rmtree(e.path, ignore_errors=True)
            removed.append(e.path)
    return removed


def _restrict_session_dir() -> None:
    """Owner-only modes for the session this process's local Ray created.

    Ray makes its session dir, ``sockets/`` and ``runtime_resources/`` 0777 so
    that users can share ``/tmp/ray``; this session is ours alone. ``/tmp/ray``
    itself stays as it is (other users' Ray instances live in it).
    """
    from ray._private import worker

    node = getattr(worker, "_global_node", None)
    session = getattr(node, "get_session_dir_path", lambda: None)()
    if session:
        from mabgrasp.jobs.state import restrict_tree

        restrict_tree(session)


@contextlib.contextmanager
def ray_session(address: str | None = None, **kwargs) -> Iterator[RaySession]:
    """Context manager around :func:`connect`; shuts down only what it started.

    Planner calls inside the block reuse the connection, so a loop over many
    shapes pays Ray's start-up once::

        with ray_session() as s:
            for shape in shapes:
                plan_distributed(shape, ...)
    """
    session = connect(address, **kwargs)
    try:
        yield session
    finally:
        session.shutdown()
