"""The planar model's entry in the model registry (:mod:`mabgrasp.models.registry`)."""

from __future__ import annotations

from typing import Any

from mabgrasp.planar.problem import GraspProblem

__all__ = ["build"]


def build(spec: Any, cfg: Any) -> GraspProblem:
    """The grasp problem of ``spec`` (an image path, a built-in name, a Shape or a
    silhouette array) under ``cfg.protocol`` (:class:`~mabgrasp.config.presets.Protocol`).
    """
    from mabgrasp.config.presets import build_problem

    return build_problem(spec, cfg.protocol)
