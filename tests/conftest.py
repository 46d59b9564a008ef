"""Shared fixtures: the Kimia-99 data in ../shared (or ``$MABGRASP_SHARED``) and small
grasp problems."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: Beside the project, or where ``MABGRASP_SHARED`` says (a git worktree elsewhere).
SHARED = Path(os.environ.get("MABGRASP_SHARED")
              or Path(__file__).resolve().parents[1].parent / "shared")
KIMIA = SHARED / "data" / "kimia99"


@pytest.fixture(scope="session")
def kimia_dir() -> Path:
    if not KIMIA.is_dir():
        pytest.fail(f"the Kimia-99 data is missing: expected it at {KIMIA}")
    return KIMIA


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
