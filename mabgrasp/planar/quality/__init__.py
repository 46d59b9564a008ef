"""Grasp quality: contacts, normals and force closure."""

from mabgrasp.planar.quality.closure import antipodal, force_closure

__all__ = ["antipodal", "force_closure"]
