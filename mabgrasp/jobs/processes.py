"""Finding and stopping one cluster's processes, through psutil and ``os.getsid``
(no ``/proc``), and free loopback ports."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from mabgrasp.jobs.state import _DRIVER_ENV_MARK, _STOP_STAGES, LOOPBACK, ClusterInfo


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
