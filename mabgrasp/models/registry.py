"""Which grasp model plans an input: an image or a built-in name is planar, a mesh 3D.

The registry is the one place that names the model packages. It imports a
model only when one of its kind is built, by module path, so the layers above
the contract never import a model's modules. Models from other distributions
declare themselves with an entry point in the group ``mabgrasp.models``
(``kind = module``). Every model module is a :class:`ModelModule`.
"""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Iterable, Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol, cast

from mabgrasp.errors import ConfigError, DatasetError, ShapeError
from mabgrasp.models.contract import GraspModel

__all__ = [
    "ENTRY_POINT_GROUP",
    "MESH_SUFFIXES",
    "ModelModule",
    "build_model",
    "builtin_names",
    "check_input",
    "expand_inputs",
    "input_files",
    "kind_results_tag",
    "model_kind",
    "model_modules",
    "results_tag",
]


class ModelModule(Protocol):
    """What a model family's registry module defines (e.g. :mod:`mabgrasp.planar.model`).

    Attributes
    ----------
    SUFFIXES : frozenset of str
        Lower-case file endings it reads (``".png"``, ``".ply"``, ...).
    RESULTS_VERSION : int
        The model's own results version: moved with every declared change of
        what the model gives for a seed. A stored answer is reused only under
        it and :data:`mabgrasp.version.RESULTS_VERSION` (the layers above).
    """

    SUFFIXES: frozenset[str]
    RESULTS_VERSION: int

    def names(self) -> list[str]:
        """Objects it plans without a file (built-in shapes)."""
        ...

    def check(self, path: str | Path) -> None:
        """Raise a :class:`~mabgrasp.errors.ShapeError` unless ``path`` is readable input."""
        ...

    def order(self, files: Sequence[Path]) -> list[Path]:
        """Its files of a dataset folder in dataset order."""
        ...

    def build(self, spec: Any, cfg: Any = None, **options: Any) -> GraspModel:
        """The model of ``spec`` under the resolved configuration ``cfg``, or
        without one from the model's own keyword ``options``."""
        ...


#: Entry-point group through which other distributions add grasp models.
ENTRY_POINT_GROUP = "mabgrasp.models"

#: File endings read as triangle meshes (trimesh's loaders).
MESH_SUFFIXES = frozenset({".obj", ".stl", ".ply", ".off", ".glb", ".gltf"})

#: The models mabgrasp ships: kind -> module with ``build(spec, cfg)``.
BUILTIN_MODELS = {"planar": "mabgrasp.planar.model", "mesh": "mabgrasp.mesh.inputs"}


def model_modules() -> dict[str, str]:
    """Every known model kind and its module: the built-in ones, then entry points."""
    found = dict(BUILTIN_MODELS)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    return found


def _module(kind: str) -> ModelModule:
    modules = model_modules()
    if kind not in modules:
        raise ConfigError(f"no grasp model of kind {kind!r} (known: {', '.join(sorted(modules))})")
    return cast(ModelModule, importlib.import_module(modules[kind]))


def _loaded_modules() -> dict[str, ModelModule]:
    """Every model module that can be imported here (a mesh model whose optional
    dependencies are missing is left out of the routing, not an error)."""
    out = {}
    for kind in model_modules():
        try:
            out[kind] = _module(kind)
        except ImportError:
            continue
    return out


def model_kind(spec: Any) -> str:
    """The model kind of an input.

    ``"mesh"`` for a mesh file, the kind of an entry-point model whose
    ``SUFFIXES`` holds the file's ending, else ``"planar"`` (images, built-in
    shape names, silhouette arrays).
    """
    if isinstance(spec, GraspModel):
        return spec.kind
    if not isinstance(spec, str | Path):
        return "planar"
    suffix = Path(spec).suffix.lower()
    if suffix in MESH_SUFFIXES:
        return "mesh"
    if suffix:
        for kind in model_modules():
            if kind not in BUILTIN_MODELS and suffix in _module(kind).SUFFIXES:
                return kind
    return "planar"


def kind_results_tag(kind: str) -> str:
    """``"<kind>-<version>"`` of a model kind: its ``RESULTS_VERSION`` now."""
    return f"{kind}-{int(_module(kind).RESULTS_VERSION)}"


@functools.lru_cache(maxsize=64)
def _suffix_tag(suffix: str) -> str:
    return kind_results_tag(model_kind(f"x{suffix}") if suffix else "planar")


def results_tag(spec: str | Path) -> str:
    """``"<kind>-<version>"``: the kind of model that plans ``spec`` (a file or a
    built-in name) and that model's ``RESULTS_VERSION``, e.g. ``"mesh-2"``.

    A result store and the committed outputs record it beside the configuration's
    hash, so a stored answer of a model whose results have moved is planned again.
    Looked up by file ending, once per ending.
    """
    return _suffix_tag(Path(str(spec)).suffix.lower())


def build_model(
    spec: Any, cfg: Any = None, *, kind: str | None = None, **options: Any
) -> GraspModel:
    """The grasp model of ``spec`` under the resolved configuration ``cfg``.

    Parameters
    ----------
    spec : str, Path, array or GraspModel
        An image path or built-in shape name (planar), a mesh path (3D), a file
        of an entry-point model, or a model already built (returned as it is).
    cfg : ResolvedConfig, optional
        The resolved configuration (:mod:`mabgrasp.config`).
    kind : str, optional
        Force a model kind instead of reading it off ``spec``.
    **options
        Without ``cfg``: the model's own keyword options (see its ``build``).

    Returns
    -------
    GraspModel
    """
    if isinstance(spec, GraspModel):
        if options:
            raise ConfigError(f"options {sorted(options)} do not apply to a built model")
        return spec
    kind = kind or model_kind(spec)
    model = _module(kind).build(spec, cfg, **options)
    if not isinstance(model, GraspModel):
        raise ConfigError(f"the {kind} model built {type(model).__name__}, not a GraspModel")
    return model


def builtin_names() -> list[str]:
    """Every object some model plans without a file (the planar built-in shapes)."""
    return [name for module in _loaded_modules().values() for name in module.names()]


def check_input(path: str | Path) -> None:
    """Raise :class:`~mabgrasp.errors.ShapeError` unless ``path`` is input a model reads
    (the job client checks a file before anything leaves the machine)."""
    p = Path(path)
    if not p.is_file():
        raise ShapeError(f"no such file: {p}")
    _module(model_kind(p)).check(p)


def input_files(folder: str | Path, *, recursive: bool = False) -> list[Path]:
    """The files of ``folder`` that some model reads, in dataset order.

    Files are grouped by model kind (in :func:`model_modules` order), each group
    in its model's dataset order; with ``recursive``, subfolders follow their
    parent, in name order.

    Raises
    ------
    DatasetError
        ``folder`` is not a folder, or holds no such file.
    """
    d = Path(folder)
    if not d.is_dir():
        raise DatasetError(f"dataset folder not found: {d}")
    modules = _loaded_modules()
    dirs = [d]
    if recursive:
        # Not hidden folders (.git, .cache) nor anything below them.
        dirs += sorted(
            p
            for p in d.rglob("*")
            if p.is_dir() and not any(part.startswith(".") for part in p.relative_to(d).parts)
        )
    out: list[Path] = []
    for sub in dirs:
        files = [p for p in sub.iterdir() if p.is_file()]
        for module in modules.values():
            mine = [p for p in files if p.suffix.lower() in module.SUFFIXES]
            out += module.order(mine) if mine else []
    if not out:
        raise DatasetError(f"no input files (images or meshes) in {d}")
    return out


def expand_inputs(
    specs: str | os.PathLike[str] | Iterable[Any], *, recursive: bool = False
) -> list[str]:
    """Object keys of ``specs``: each folder becomes its input files
    (:func:`input_files`), files become absolute paths, built-in names stay;
    duplicates are dropped.

    Raises
    ------
    DatasetError
        A folder without input files.
    ShapeError
        A spec that is neither a file, a folder nor a built-in name.
    """
    builtin = set(builtin_names())
    out: dict[str, None] = {}
    for spec in [specs] if isinstance(specs, str | os.PathLike) else specs:
        if not isinstance(spec, str | os.PathLike):
            raise ConfigError(f"paths: {spec!r} is not a path or a shape name")
        s = os.fspath(spec)
        p = Path(s)
        if p.is_dir():
            for f in input_files(p, recursive=recursive):
                out.setdefault(str(f.resolve()), None)
        elif p.is_file():
            out.setdefault(str(p.resolve()), None)
        elif s in builtin:
            out.setdefault(s, None)
        else:
            raise ShapeError(f"{s!r} is neither a folder, a file nor a built-in shape")
    return list(out)
