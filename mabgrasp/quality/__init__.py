"""Grasp quality: contacts, normals and force closure."""

from mabgrasp.quality.closure import antipodal, force_closure

__all__ = ["antipodal", "force_closure"]
