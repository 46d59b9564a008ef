"""The mesh model's entry in the model registry (:mod:`mabgrasp.models.registry`).

Kept light, as :mod:`mabgrasp.planar.model` is: routing inputs, listing a
dataset's files or checking an upload must not load trimesh, SciPy and the
numba kernels; :func:`build` and :func:`check` load them when called.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mabgrasp.models.registry import MESH_SUFFIXES

if TYPE_CHECKING:
    from mabgrasp.mesh.model import MeshGraspModel

__all__ = ["RESULTS_VERSION", "SUFFIXES", "build", "check", "names", "order"]

#: Mesh file endings (trimesh's loaders).
SUFFIXES = MESH_SUFFIXES


#: The mesh model's results version. History: 1, the first mesh model; 2, the
#: open hand checked as three boxes (fingers with their depth, the palm's full
#: cross-section) instead of nine lines, as the physics check builds it.
RESULTS_VERSION = 2


def names() -> list[str]:
    """No mesh is planned without a file."""
    return []


def check(path: str | Path) -> None:
    """Raise :class:`~mabgrasp.errors.MeshError` unless ``path`` loads as a mesh."""
    from mabgrasp.mesh.loading import load_mesh

    load_mesh(path)


def order(files: Sequence[Path]) -> list[Path]:
    """Mesh files of a dataset folder, by name."""
    return sorted(files, key=lambda p: p.name)


def build(spec: Any, cfg: Any = None, **options: Any) -> MeshGraspModel:
    """:func:`mabgrasp.mesh.model.build`."""
    from mabgrasp.mesh.model import build as build_mesh

    return build_mesh(spec, cfg, **options)
