"""Grasps in the input image's frame (pixels) and in metres: the result's ``schema 2``.

The planner works in the ``M x M`` workspace, where the silhouette was padded,
cropped, centred and scaled (:func:`mabgrasp.planar.shapes.shape_from_mask`, which
records the map as :class:`~mabgrasp.planar.shapes.ImageFrame`). This module carries a
grasp back: the ``pixel`` object is in the input image's pixels (origin at the
top-left corner, ``x`` to the right, ``y`` down), the ``metric`` object the same
in metres given the size of a pixel.

A grasp object (``pixel`` or ``metric``) has

* ``j1``, ``j2``: the jaws' start points;
* ``contacts``: the two contacts ``[x, y]`` on the GPIS mean shape, or None when
  the axis misses it;
* ``center``: the midpoint of the contacts (the axis centre when there are none);
* ``angle_rad``: the axis direction from ``j1`` to ``j2``, in ``[0, pi)``, from
  ``+x`` towards ``+y`` (clockwise on the screen, since ``y`` points down);
* ``width``: the distance between the contacts, the opening the jaws close from
  (None without contacts).
"""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.planar.shapes import ImageFrame


def grasp_in_image(grasp: dict, angle: float, frame: ImageFrame) -> dict:
    """The ``pixel`` object of a grasp given in grid units.

    Parameters
    ----------
    grasp : dict
        ``j1``, ``j2`` and ``contacts`` in grid coordinates, as
        :meth:`~mabgrasp.planar.problem.GraspProblem.grasp` returns them.
    angle : float
        The candidate's axis angle (rad) in the grid; turned by the frame's rotation.
    frame : ImageFrame

    Returns
    -------
    dict
        See the module docstring; lengths in pixels.
    """
    d = np.asarray(frame.rotation, dtype=np.float64) @ np.array([math.cos(angle), math.sin(angle)])
    image_angle = math.atan2(d[1], d[0])
    j1 = frame.to_image(grasp["j1"])
    j2 = frame.to_image(grasp["j2"])
    contacts = grasp.get("contacts")
    if contacts is not None:
        c = frame.to_image(contacts)
        center = 0.5 * (c[0] + c[1])
        width = float(np.linalg.norm(c[1] - c[0]))
        contacts_out = c.tolist()
    else:
        center = 0.5 * (j1 + j2)
        width = None
        contacts_out = None
    return {"j1": j1.tolist(), "j2": j2.tolist(), "contacts": contacts_out,
            "center": center.tolist(), "angle_rad": float(image_angle % math.pi), "width": width}


def scaled(obj: dict, factor: float) -> dict:
    """A grasp object with every length multiplied by ``factor`` (pixels -> metres)."""
    def mul(v):
        return None if v is None else (np.asarray(v, dtype=np.float64) * factor).tolist()

    return {"j1": mul(obj["j1"]), "j2": mul(obj["j2"]), "contacts": mul(obj["contacts"]),
            "center": mul(obj["center"]), "angle_rad": obj["angle_rad"],
            "width": None if obj["width"] is None else obj["width"] * factor}


def frame_objects(problem, arm: int, grasp: dict | None, pixel_size: float | None) -> dict:
    """``{"pixel": ..., "metric": ...}`` for one arm (empty without an image frame)."""
    frame = problem.shape.frame
    if grasp is None or frame is None:
        return {}
    pix = grasp_in_image(grasp, float(problem.candidates.angles[arm]), frame)
    out = {"pixel": pix}
    if pixel_size is not None:
        out["metric"] = scaled(pix, pixel_size)
    return out
