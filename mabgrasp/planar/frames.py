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

from mabgrasp.errors import ConfigError, check_int, check_real
from mabgrasp.planar.shapes import ImageFrame

#: Version of the ``--json`` object: 2 added ``pixel``, ``metric``, ``top`` and ``schema``.
SCHEMA = 2


def check_pixel_size(value: float | None) -> float | None:
    """``value`` (metres per pixel) as a float, or :class:`ConfigError`."""
    if value is None:
        return None
    return check_real("pixel_size (metres)", value, 0.0, low_open=True)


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


def top_grasps(problem, posterior, n: int, pixel_size: float | None = None,
               level: float = 0.95) -> list[dict]:
    """The ``n`` arms of highest posterior mean, best first, with their geometry.

    Parameters
    ----------
    problem : GraspProblem
    posterior : BetaPosterior
        The plan's posterior over the ``K`` arms.
    n : int
        How many (at most K).
    pixel_size : float, optional
        Metres per pixel; adds ``metric``.
    level : float
        Credible level of the intervals.

    Returns
    -------
    list of dict
        ``arm``, ``p_f`` (posterior mean), ``ci_low``, ``ci_high``, ``pulls``, ``j1``,
        ``j2``, ``contacts`` (grid units), ``pixel`` and (with ``pixel_size``) ``metric``.
    """

    n = check_int("top", n, 1)
    mean = np.asarray(posterior.mean(), dtype=np.float64)
    # Ties broken by arm index, so the order is reproducible.
    order = np.lexsort((np.arange(mean.size), -mean))[: min(n, mean.size)]
    lo, hi = posterior.interval(order, level)
    pulls = posterior.pulls[order]
    rows = []
    for i, k in enumerate(order.tolist()):
        g = problem.grasp(k)
        row = {"arm": int(k), "p_f": float(mean[k]), "ci_low": float(lo[i]),
               "ci_high": float(hi[i]), "pulls": int(round(float(pulls[i]))), **g}
        row.update(frame_objects(problem, k, g, pixel_size))
        rows.append(row)
    return rows


def plan_json(problem, result, posterior=None, *, top: int | None = None,
              pixel_size: float | None = None) -> dict:
    """The ``mabgrasp plan --json`` object (schema 2) of one plan.

    Parameters
    ----------
    problem : GraspProblem
    result : PlanResult
    posterior : BetaPosterior, optional
        Needed for ``top``.
    top : int, optional
        Add ``top``: the ``top`` arms of highest posterior mean (:func:`top_grasps`).
    pixel_size : float, optional
        Metres per input-image pixel; adds ``metric`` objects.

    Returns
    -------
    dict
        ``result.to_dict()`` plus ``schema``, ``pixel`` (when the shape came from
        an image or a built-in raster), ``metric`` and ``top``.
    """
    pixel_size = check_pixel_size(pixel_size)
    d = {"schema": SCHEMA, **result.to_dict()}
    d.update(frame_objects(problem, result.best_arm, result.grasp, pixel_size))
    if top is not None:
        if posterior is None:
            raise ConfigError("top needs the plan's posterior")
        d["top"] = top_grasps(problem, posterior, top, pixel_size)
    return d


def describe_frames(d: dict) -> list[str]:
    """Human-readable lines for the ``pixel``, ``metric`` and ``top`` parts of ``d``."""
    lines = []
    for key, unit, scale in (("pixel", "px", 1.0), ("metric", "mm", 1e3)):
        g = d.get(key)
        if not g:
            continue
        c = g["center"]
        text = f"in the image ({unit}): centre ({c[0] * scale:.1f}, {c[1] * scale:.1f})" \
            f"  angle {math.degrees(g['angle_rad']):.1f} deg"
        if g["width"] is not None:
            text += f"  width {g['width'] * scale:.1f}"
        if g["contacts"] is not None:
            a, b = g["contacts"]
            text += f"  contacts ({a[0] * scale:.1f}, {a[1] * scale:.1f}) " \
                f"({b[0] * scale:.1f}, {b[1] * scale:.1f})"
        lines.append(text)
    for i, row in enumerate(d.get("top") or []):
        pix = row.get("pixel") or {}
        where = ""
        if pix:
            where = f"  centre ({pix['center'][0]:.1f}, {pix['center'][1]:.1f}) px"
        lines.append(f"#{i + 1} arm {row['arm']}: P_F {row['p_f']:.3f} "
                     f"[{row['ci_low']:.3f}, {row['ci_high']:.3f}]  {row['pulls']} pulls{where}")
    return lines
