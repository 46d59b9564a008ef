"""Every Ray that ``plan --parallel`` starts in-process listens on loopback only."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.ray

# In a fresh interpreter, so that this process's own test Ray is not reused.
_PROBE = textwrap.dedent("""
    import json, os, time
    import psutil
    from mabgrasp.distributed.session import connect

    session = connect(num_cpus=1)
    try:
        import ray

        @ray.remote
        def one():
            return 1

        ray.get([one.remote() for _ in range(2)])  # start workers too
        time.sleep(1.0)
        procs = psutil.Process().children(recursive=True)
        listen = []
        for p in procs:
            try:
                conns = p.net_connections(kind="inet")
            except psutil.Error:
                continue
            listen += [[p.name(), c.laddr.ip, c.laddr.port] for c in conns
                       if c.status == psutil.CONN_LISTEN]
        session_dir = ray._private.worker._global_node.get_session_dir_path()
        shared = [d for d, _, _ in os.walk(session_dir) if os.stat(d).st_mode & 0o077]
        print(json.dumps({"procs": len(procs), "listen": listen, "shared_dirs": shared,
                          "node_ip": ray.util.get_node_ip_address(),
                          "env_after": os.environ.get("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")}))
    finally:
        session.shutdown()
""")


def _loopback(ip: str) -> bool:
    if ip.startswith("::ffff:"):  # IPv4-mapped IPv6
        ip = ip[len("::ffff:"):]
    return ip.startswith("127.") or ip == "::1"


def test_in_process_ray_listens_on_loopback_only():
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    r = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                       timeout=180, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["procs"] >= 3, d            # GCS, raylet, agents, workers
    assert len(d["listen"]) >= 3, d      # found their listening sockets
    outside = [row for row in d["listen"] if not _loopback(row[1])]
    assert not outside, outside
    assert d["node_ip"] == "127.0.0.1"
    # The session's directories (sockets/, runtime_resources/, ...) are 0700.
    assert d["shared_dirs"] == [], d["shared_dirs"]
    # The switch was set for ray.init only.
    assert d["env_after"] is None
