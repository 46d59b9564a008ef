"""A dataset run on Ray ended by SIGTERM: exit 143, no Ray noise, nothing left."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mabgrasp.dataset.store import read_records
from mabgrasp.distributed.session import PRIVATE_PREFIX

pytestmark = pytest.mark.ray

ROOT = Path(__file__).resolve().parents[2]


def _private_dir_of(pid: int) -> Path | None:
    for d in Path("/tmp").glob(f"{PRIVATE_PREFIX}*"):
        try:
            if (d / "owner").read_text().split()[0] == str(pid):
                return d
        except (OSError, IndexError):
            continue
    return None


def test_sigterm_during_a_dataset_run_exits_143_quietly(tmp_path, kimia_dir):
    d = tmp_path / "shapes"
    d.mkdir()
    for name in sorted(p.name for p in kimia_dir.iterdir())[:6]:
        shutil.copy(kimia_dir / name, d / name)
    out = tmp_path / "r.jsonl"
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mabgrasp", "plan", str(d), "--out", str(out), "--workers", "1",
         "--grasps", "300", "--max-pulls", "30000", "--no-progress"],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()  # the first object is done: Ray is up
        assert first, proc.stderr.read()
        private = _private_dir_of(proc.pid)
        assert private is not None and private.exists()
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        _, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert "SIGTERM received" not in err and "PC: @" not in err, err
    assert "Started a local Ray instance" not in err, err
    assert "Traceback" not in err, err
    assert not private.exists(), "the run's private Ray dir was left behind"
    assert time.monotonic() - t0 < 60
    recs = list(read_records(out))
    assert 1 <= len(recs) < 6 and all(r["status"] == "ok" for r in recs)
