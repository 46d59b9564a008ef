"""The reward kernel compiled in a second process on a cold numba cache
(:mod:`mabgrasp.mesh.warmup`): the child's compile must be the one a real
model's sampler then loads, and the parent must wait for it before a pull."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from mabgrasp.mesh import warmup

ROOT = Path(__file__).resolve().parents[2]

# Builds and pulls a small box in a process whose numba cache the child filled,
# printing the functions numba compiled there.
_CHECK = r"""
import numpy as np, trimesh
from numba.core import event
names = []
class L(event.Listener):
    def on_start(self, ev):
        names.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
with event.install_listener("numba:compile", L()):
    from mabgrasp.mesh.loading import mesh_from_arrays
    from mabgrasp.mesh.model import build
    tm = trimesh.creation.box(extents=(0.04, 0.05, 0.07))
    m = build(mesh_from_arrays(tm.vertices, tm.faces, name="box"), n_grasps=20, grid=24)
    r = m.sampler(0).pull(np.arange(m.n_arms), np.zeros(m.n_arms, np.int64))
print(" ".join(names))
"""


def test_the_child_compiles_the_kernel_a_real_model_then_loads(tmp_path):
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
        warmup.ENV: "0",
        "PYTHONPATH": str(ROOT),
    }
    child = subprocess.run(
        [sys.executable, "-m", "mabgrasp.mesh._warm_kernel"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert child.returncode == 0, child.stderr
    r = subprocess.run(
        [sys.executable, "-c", _CHECK],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr
    compiled = set(r.stdout.split())
    assert "_try_axes" in compiled  # the cache was cold for what the child left alone
    assert "evaluate_batch" not in compiled and "_simulate" not in compiled


class _Child:
    def __init__(self):
        self.waited = False

    def wait(self, timeout=None):
        self.waited = True
        return 0


def test_start_only_on_a_cold_cache_and_join_waits(monkeypatch):
    started = []

    def popen(argv, **kwargs):
        started.append((argv, kwargs["env"]))
        return _Child()

    monkeypatch.setattr(warmup.subprocess, "Popen", popen)
    monkeypatch.setattr(warmup, "_child", None)
    monkeypatch.delenv(warmup.ENV, raising=False)
    monkeypatch.setattr(warmup, "kernel_cached", lambda: True)
    assert warmup.start() is False and not started
    monkeypatch.setattr(warmup, "kernel_cached", lambda: False)
    monkeypatch.setenv(warmup.ENV, "0")
    assert warmup.start() is False and not started
    monkeypatch.delenv(warmup.ENV)
    assert warmup.start() is True and len(started) == 1
    argv, env = started[0]
    assert argv[1:] == ["-m", "mabgrasp.mesh._warm_kernel"] and env[warmup.ENV] == "0"
    assert env["PYTHONPATH"].split(os.pathsep)[0] == str(ROOT)  # this checkout's mabgrasp
    child = warmup._child
    warmup.join()
    assert child.waited and warmup._child is None
    warmup.join()  # nothing left to wait for


def test_telling_a_ray_worker_never_starts_ray(monkeypatch):
    # ray.get_runtime_context() initialises a local Ray in a plain process: the
    # check must ask is_initialized() first and go no further when it is not.
    import types

    calls = []
    fake = types.SimpleNamespace(
        is_initialized=lambda: calls.append("is_initialized") or False,
        get_runtime_context=lambda: calls.append("get_runtime_context"),
        init=lambda *a, **k: calls.append("init"),
    )
    monkeypatch.setitem(sys.modules, "ray", fake)
    assert warmup._in_ray_worker() is False
    assert calls == ["is_initialized"]
