"""Shared fixtures: the Kimia-99 data in ../shared (or ``$MABGRASP_SHARED``) and small
grasp problems."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

#: Beside the project, or where ``MABGRASP_SHARED`` says (a git worktree elsewhere).
SHARED = Path(os.environ.get("MABGRASP_SHARED")
              or Path(__file__).resolve().parents[1].parent / "shared")
KIMIA = SHARED / "data" / "kimia99"
OCRTOC = SHARED / "data" / "meshes" / "ocrtoc"

# The outside test model (tests/plugins/mabgrasp_toy.py and its entry point):
# on this process's path and on that of every process it starts, Ray's
# workers and the job clusters included, before any of them starts.
PLUGINS = Path(__file__).resolve().parent / "plugins"
if str(PLUGINS) not in sys.path:
    sys.path.insert(0, str(PLUGINS))
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(PLUGINS), os.environ.get("PYTHONPATH", "")) if p)
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


# ``ray_session`` starts one local in-process Ray instance per test session
# (``address="local"``, so it never attaches to another user's cluster on this
# machine). The fault-tolerance module needs a multi-node ``Cluster`` of its own:
# it disconnects this instance for its duration and calls :func:`init_local_ray`
# again afterwards, so tests running later still find Ray up.
def init_local_ray() -> None:
    """The one way these tests start Ray in-process."""
    import ray

    if not ray.is_initialized():
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)


@pytest.fixture(scope="session")
def ray_session():
    import ray

    init_local_ray()
    yield ray
    if ray.is_initialized():
        ray.shutdown()


@pytest.fixture(scope="session")
def local_ray_init():
    """:func:`init_local_ray`, for modules that must reconnect after their own cluster."""
    return init_local_ray


@pytest.fixture()
def toy_model_file(tmp_path):
    """``toy_model_file(name, n_arms, best, seed=0)``: a ``.toy`` input of the outside
    test model, written under ``tmp_path``."""
    import json

    def write(name: str, n_arms: int, best: int, seed: int = 0) -> Path:
        path = tmp_path / f"{name}.toy"
        path.write_text(json.dumps({"n_arms": n_arms, "best": best, "seed": seed}))
        return path

    return write


@pytest.fixture(scope="session")
def kimia_dir() -> Path:
    if not KIMIA.is_dir():
        pytest.fail(f"the Kimia-99 data is missing: expected it at {KIMIA}")
    return KIMIA


@pytest.fixture(scope="session")
def ocrtoc_dir() -> Path:
    """The 26 scanned OCRTOC meshes of ``../shared/data/meshes``."""
    if not OCRTOC.is_dir():
        pytest.fail(f"the OCRTOC meshes are missing: expected them at {OCRTOC}")
    return OCRTOC


@pytest.fixture(scope="session")
def fish_problem():
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    return build_problem(builtin_shape("fish"), n_grasps=200, seed=1)


@pytest.fixture(scope="session")
def kimia_problem(kimia_dir):
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import load_shape

    return build_problem(load_shape(kimia_dir / "trainimage9_3.png"), n_grasps=300, seed=0)
