"""Analytic solids for the mesh tests: meshes made here, with closed-form SDFs."""

from __future__ import annotations

import numpy as np
import trimesh

from mabgrasp.mesh.loading import Mesh, mesh_from_arrays


def as_mesh(tm: trimesh.Trimesh, name: str) -> Mesh:
    return mesh_from_arrays(np.asarray(tm.vertices), np.asarray(tm.faces), name=name)


def box(extents=(0.04, 0.04, 0.06)) -> Mesh:
    return as_mesh(trimesh.creation.box(extents=extents), "box")


def sphere(radius=0.025, subdivisions=4) -> Mesh:
    return as_mesh(trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius), "sphere")


def cylinder(radius=0.02, height=0.08) -> Mesh:
    return as_mesh(trimesh.creation.cylinder(radius=radius, height=height, sections=128), "cyl")


def box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def cylinder_sdf(p: np.ndarray, radius: float, half_height: float) -> np.ndarray:
    q = np.stack([np.linalg.norm(p[:, :2], axis=1) - radius, np.abs(p[:, 2]) - half_height], 1)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
