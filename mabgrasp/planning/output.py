"""A plan as the ``--json`` object (``schema 2``) and its text lines, for any grasp model.

The object is :meth:`PlanResult.to_dict` with the best arm's geometry from the
model (:meth:`~mabgrasp.models.contract.GraspModel.grasp`), the model's further
frames (:meth:`~mabgrasp.models.contract.GraspModel.frames`; for a planar model
the input image's ``pixel`` frame and the ``metric`` one, described in
:mod:`mabgrasp.planar.frames`) and optionally the ``top`` arms.
"""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.errors import ConfigError, check_int, check_real

__all__ = [
    "SCHEMA",
    "candidate_counts",
    "check_pixel_size",
    "describe_frames",
    "plan_json",
    "shortfall_notice",
    "top_grasps",
]

#: Version of the ``--json`` object: 2 added ``pixel``, ``metric``, ``top`` and ``schema``.
SCHEMA = 2


def check_pixel_size(value: float | None) -> float | None:
    """``value`` (metres per pixel) as a float, or :class:`ConfigError`."""
    if value is None:
        return None
    return check_real("pixel_size (metres)", value, 0.0, low_open=True)


def top_grasps(
    model, posterior, n: int, pixel_size: float | None = None, level: float = 0.95
) -> list[dict]:
    """The ``n`` arms of highest posterior mean, best first, with their geometry.

    Parameters
    ----------
    model : GraspModel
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
        ``arm``, ``p_f`` (posterior mean), ``ci_low``, ``ci_high``, ``pulls``, the
        model's grasp geometry (:meth:`GraspModel.grasp`) and its further frames
        (:meth:`GraspModel.frames`: planar ``pixel`` and ``metric``).
    """

    n = check_int("top", n, 1)
    mean = np.asarray(posterior.mean(), dtype=np.float64)
    # Ties broken by arm index, so the order is reproducible.
    order = np.lexsort((np.arange(mean.size), -mean))[: min(n, mean.size)]
    lo, hi = posterior.interval(order, level)
    pulls = posterior.pulls[order]
    rows = []
    for i, k in enumerate(order.tolist()):
        g = model.grasp(k)
        row = {
            "arm": int(k),
            "p_f": float(mean[k]),
            "ci_low": float(lo[i]),
            "ci_high": float(hi[i]),
            "pulls": int(round(float(pulls[i]))),
            **g,
        }
        row.update(model.frames(k, g, pixel_size=pixel_size))
        rows.append(row)
    return rows


def plan_json(
    model, result, posterior=None, *, top: int | None = None, pixel_size: float | None = None
) -> dict:
    """The ``mabgrasp plan --json`` object (schema 2) of one plan.

    Parameters
    ----------
    model : GraspModel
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
        an image or a built-in raster), ``metric``, ``top``, and ``candidates``
        when the model has fewer candidate grasps than asked for
        (:func:`candidate_counts`).
    """
    pixel_size = check_pixel_size(pixel_size)
    d = {"schema": SCHEMA, **result.to_dict(), **candidate_counts(model)}
    d.update(model.frames(result.best_arm, result.grasp, pixel_size=pixel_size))
    if top is not None:
        if posterior is None:
            raise ConfigError("top needs the plan's posterior")
        d["top"] = top_grasps(model, posterior, top, pixel_size)
    return d


def candidate_counts(model) -> dict:
    """``{"candidates": {"requested": R, "sampled": K}}`` when ``model`` has fewer
    candidate grasps ``K`` than the ``R`` asked for (its candidate sampler ran
    dry), else ``{}``.

    Parameters
    ----------
    model : GraspModel

    Returns
    -------
    dict
    """
    requested, sampled = int(model.requested_arms), int(model.n_arms)
    if requested <= sampled:
        return {}
    return {"candidates": {"requested": requested, "sampled": sampled}}


def shortfall_notice(d: dict, name: str) -> str | None:
    """The one-line stderr notice of a plan's ``--json`` object ``d`` whose
    candidate sampler ran dry (:func:`candidate_counts`), else None."""
    c = d.get("candidates")
    if not c:
        return None
    return (
        f"mabgrasp: notice: {name}: {c['sampled']} of the {c['requested']} candidate "
        "grasps requested: the candidate sampler found no more"
    )


def describe_frames(d: dict) -> list[str]:
    """Human-readable lines for the ``pixel``, ``metric`` and ``top`` parts of ``d``."""
    lines = []
    for key, unit, scale in (("pixel", "px", 1.0), ("metric", "mm", 1e3)):
        g = d.get(key)
        if not g:
            continue
        c = g["center"]
        text = (
            f"in the image ({unit}): centre ({c[0] * scale:.1f}, {c[1] * scale:.1f})"
            f"  angle {math.degrees(g['angle_rad']):.1f} deg"
        )
        if g["width"] is not None:
            text += f"  width {g['width'] * scale:.1f}"
        if g["contacts"] is not None:
            a, b = g["contacts"]
            text += (
                f"  contacts ({a[0] * scale:.1f}, {a[1] * scale:.1f}) "
                f"({b[0] * scale:.1f}, {b[1] * scale:.1f})"
            )
        lines.append(text)
    for i, row in enumerate(d.get("top") or []):
        pix = row.get("pixel") or {}
        where = ""
        if pix:
            where = f"  centre ({pix['center'][0]:.1f}, {pix['center'][1]:.1f}) px"
        lines.append(
            f"#{i + 1} arm {row['arm']}: P_F {row['p_f']:.3f} "
            f"[{row['ci_low']:.3f}, {row['ci_high']:.3f}]  {row['pulls']} pulls{where}"
        )
    return lines
