"""The planar model's entry in the model registry (:mod:`mabgrasp.models.registry`).

Kept light: the registry reads :data:`SUFFIXES` and :func:`names` to route
inputs without loading the pipeline (numba, OpenCV, SciPy).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mabgrasp.errors import ConfigError
from mabgrasp.planar.formats import IMAGE_SUFFIXES, dataset_order

if TYPE_CHECKING:
    from mabgrasp.planar.problem import GraspProblem

__all__ = ["RESULTS_VERSION", "SUFFIXES", "build", "check", "names", "order"]

#: Image file endings read as silhouettes (OpenCV's decoders).
SUFFIXES = IMAGE_SUFFIXES

#: The planar model's results version (history: 1, the first pinned; the
#: digests of ``tests/results_pins.json`` pin it with the layers above).
RESULTS_VERSION = 1


def names() -> list[str]:
    """The built-in procedural shapes, planned without a file."""
    from mabgrasp.planar.builtin_shapes import builtin_masks

    return list(builtin_masks())


def check(path: str | Path) -> None:
    """Raise :class:`~mabgrasp.errors.ShapeError` unless ``path`` decodes as an image."""
    from mabgrasp.planar.shapes import check_image

    check_image(path)


def order(files: Sequence[Path]) -> list[Path]:
    """Image files in dataset order: by class label, then the numbers in the name."""
    return dataset_order(files)


def build(spec: Any, cfg: Any = None, **options: Any) -> GraspProblem:
    """The grasp problem of ``spec`` (an image path, a built-in name, a Shape or a
    silhouette array).

    Parameters
    ----------
    spec : str, Path, Shape or array
    cfg : ResolvedConfig, optional
        Build under ``cfg.protocol`` (:class:`~mabgrasp.config.presets.Protocol`).
    **options
        Without ``cfg``: ``grid_size`` (default 40) and the keyword arguments of
        :func:`~mabgrasp.planar.problem.build_problem` (``n_grasps``, ``seed``,
        ``uncertainty``, ...), whose defaults are the paper's text.
    """
    if cfg is not None:
        from mabgrasp.config.presets import build_problem as build_under

        if options:
            raise ConfigError(f"options {sorted(options)} go with cfg=None only")
        return build_under(spec, cfg.protocol)
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import Shape, resolve_shape

    _check_options(options)
    grid_size = options.pop("grid_size", 40)
    shape = spec if isinstance(spec, Shape) else resolve_shape(spec, grid_size=grid_size)
    return build_problem(shape, **options)


def _check_options(options: dict) -> None:
    """ConfigError naming an option the planar model does not take (rather than a
    TypeError naming the internal build_problem())."""
    import inspect

    from mabgrasp.planar.problem import build_problem

    known = ["grid_size", *(n for n in inspect.signature(build_problem).parameters
                            if n != "shape")]
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise ConfigError(f"unknown argument {unknown[0]!r}; the planar model takes "
                          f"{', '.join(known)}")
