"""The private Ray temp dirs of runs that are gone (``kill -9``) are removed by the
next run."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from mabgrasp.distributed.session import PRIVATE_PREFIX, _start_time, clean_stale_dirs


def _dir(parent, name: str, owner: str | None = None, age_s: float = 0.0):
    d = parent / f"{PRIVATE_PREFIX}{name}"
    (d / "r").mkdir(parents=True)
    if owner is not None:
        (d / "owner").write_text(owner)
    if age_s:
        t = time.time() - age_s
        os.utime(d, (t, t))
    return d


def test_dirs_of_gone_runs_are_removed_live_ones_kept(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead_start = _start_time(dead.pid)
    dead.wait()
    me = os.getpid()
    dead_dir = _dir(tmp_path, "dead", f"{dead.pid} {dead_start}\n")
    live_dir = _dir(tmp_path, "live", f"{me} {_start_time(me)}\n")
    old_dir = _dir(tmp_path, "old", age_s=3600)  # no owner file (an older mabgrasp's)
    young_dir = _dir(tmp_path, "young")  # maybe a run between mkdtemp and its owner file
    used_dir = _dir(tmp_path, "used", age_s=3600)
    other = tmp_path / "not-ours"
    other.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)",
                               str(used_dir / "r")])
    try:
        removed = clean_stale_dirs(str(tmp_path))
    finally:
        holder.kill()
        holder.wait()
    assert sorted(removed) == sorted([str(dead_dir), str(old_dir)])
    assert not dead_dir.exists() and not old_dir.exists()
    assert live_dir.exists() and young_dir.exists() and used_dir.exists() and other.exists()


def test_a_reused_pid_does_not_keep_a_dir(tmp_path):
    # The owner's pid is alive (this process) but started at another time.
    d = _dir(tmp_path, "reused", f"{os.getpid()} 1\n")
    assert clean_stale_dirs(str(tmp_path)) == [str(d)]


def test_a_jobs_cluster_dir_is_left_to_cluster_stop(tmp_path):
    from mabgrasp.jobs.state import TOKEN_FILE_NAME

    d = _dir(tmp_path, "cluster")
    (d / TOKEN_FILE_NAME).write_text("t")
    t = time.time() - 3600
    os.utime(d, (t, t))
    assert clean_stale_dirs(str(tmp_path)) == [] and d.exists()
