"""Compiling the reward kernel in a second process while the model is built.

With an empty numba cache the first mesh plan compiles everything: the SDF,
camera and candidate functions while the model is built, the policy's
functions, then the reward kernel (:func:`mabgrasp.mesh.kernel.evaluate_batch`,
about 14 s of one core's CPU of the ~40 s, measured in ``docs/meshes.md``).
The kernel needs nothing of the model but the types of its inputs, so
:func:`start` compiles it in a child process (``python -m
mabgrasp.mesh._warm_kernel``) on a small synthetic model of the same types, while
this process builds the model; the child writes numba's cache and
:func:`join`, called before the first pull, waits for it, so the kernel is
loaded from the cache instead of compiled a second time. On a machine with
a free second core this takes the kernel's compile off the critical path.

It is not started when the kernel is already cached, on one CPU, inside a Ray
worker (a dataset's objects already fill the cores) or with
``MABGRASP_BACKGROUND_COMPILE=0``. Any failure of the child only means the
kernel is compiled here, as without it.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["ENV", "join", "kernel_cached", "start"]

#: Set to ``0`` to compile everything in the planning process.
ENV = "MABGRASP_BACKGROUND_COMPILE"

#: Seconds :func:`join` waits for the child at most.
JOIN_TIMEOUT_S = 300.0

_child: subprocess.Popen | None = None


def kernel_cached() -> bool:
    """Whether numba's cache holds a current compile of the reward kernel (True
    too when that cannot be told: then nothing is started)."""
    from mabgrasp.mesh.kernel import evaluate_batch

    try:
        return bool(evaluate_batch._cache._cache_file._load_index())
    except Exception:  # numba internals: on any doubt, do nothing
        return True


def _in_ray_worker() -> bool:
    """Whether this process is a Ray worker (never initialising Ray to tell)."""
    ray = sys.modules.get("ray")
    if ray is None or not ray.is_initialized():
        return False
    try:
        from ray._private.worker import WORKER_MODE, global_worker

        return global_worker.mode == WORKER_MODE
    except Exception:  # Ray's internals moved: inside Ray, start nothing
        return True


def _child_env() -> dict[str, str]:
    """This environment, with this process's mabgrasp first on the path (the
    child must compile the very files this process loads: numba's cache is
    per source file)."""
    import mabgrasp

    root = os.path.dirname(os.path.dirname(os.path.abspath(mabgrasp.__file__)))
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, ENV: "0", "PYTHONPATH": root + (os.pathsep + path if path else "")}


def start() -> bool:
    """Start compiling the kernel in a child process, when it helps (see the
    module docstring). Returns whether a child was started."""
    global _child
    if _child is not None:
        return True
    if os.environ.get(ENV, "1") == "0" or (os.cpu_count() or 1) < 2 or _in_ray_worker():
        return False
    if kernel_cached():
        return False
    try:
        _child = subprocess.Popen(
            [sys.executable, "-m", "mabgrasp.mesh._warm_kernel"],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=_child_env(),
        )
    except OSError:
        return False
    return True


def join() -> None:
    """Wait for a started child (at most :data:`JOIN_TIMEOUT_S`); a no-op when
    none runs."""
    global _child
    child, _child = _child, None
    if child is None:
        return
    try:
        child.wait(JOIN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()
