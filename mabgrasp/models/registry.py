"""Which grasp model plans an input: an image or a built-in name is planar, a mesh 3D.

The registry is the one place that names the model packages; it imports them
only when a model of that kind is built, by module path, so the layers above
the contract never import a model's modules.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mabgrasp.errors import ConfigError
from mabgrasp.models.contract import GraspModel

__all__ = ["MESH_SUFFIXES", "build_model", "model_kind", "register_model"]

#: File endings read as triangle meshes (trimesh's loaders).
MESH_SUFFIXES = frozenset({".obj", ".stl", ".ply", ".off", ".glb", ".gltf"})

#: Model kind -> module with ``build(spec, cfg) -> GraspModel``.
_MODULES: dict[str, str] = {
    "planar": "mabgrasp.planar.model",
    "mesh": "mabgrasp.mesh.model",
}


def register_model(kind: str, module: str) -> None:
    """Register a model family: ``module`` defines ``build(spec, cfg) -> GraspModel``.

    Parameters
    ----------
    kind : str
        The name inputs are routed to (see :func:`model_kind`).
    module : str
        Importable module path.
    """
    if not kind or not module:
        raise ConfigError("a model needs a kind and a module")
    _MODULES[kind] = module


def model_kind(spec: Any) -> str:
    """The model kind of an input: ``"mesh"`` for a mesh file, else ``"planar"``.

    Parameters
    ----------
    spec : str, Path, or an object with a ``model_kind`` attribute
    """
    if isinstance(spec, GraspModel):
        return spec.kind
    if isinstance(spec, str | Path) and Path(spec).suffix.lower() in MESH_SUFFIXES:
        return "mesh"
    return "planar"


def build_model(spec: Any, cfg: Any, *, kind: str | None = None) -> GraspModel:
    """The grasp model of ``spec`` under the resolved configuration ``cfg``.

    Parameters
    ----------
    spec : str, Path, array or GraspModel
        An image path or built-in shape name (planar), a mesh path (3D), or a
        model already built (returned as it is).
    cfg : ResolvedConfig
        The resolved configuration (:mod:`mabgrasp.config.resolve`).
    kind : str, optional
        Force a model kind instead of reading it off ``spec``.

    Returns
    -------
    GraspModel
    """
    import importlib

    if isinstance(spec, GraspModel):
        return spec
    kind = kind or model_kind(spec)
    module = _MODULES.get(kind)
    if module is None:
        raise ConfigError(f"no grasp model of kind {kind!r} (known: {sorted(_MODULES)})")
    model = importlib.import_module(module).build(spec, cfg)
    if not isinstance(model, GraspModel):
        raise ConfigError(f"{module}.build returned {type(model).__name__}, not a GraspModel")
    return model
