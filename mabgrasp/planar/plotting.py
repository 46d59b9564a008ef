"""Pictures: the GPIS-Blur rendering with grasps, and convergence curves.

GPIS-Blur (Mahler et al. 2015, used in Laskey et al., Fig. 5) draws the shape so
that uncertain parts of the boundary look blurrier. Here each pixel shows the
posterior probability that it lies inside the object, ``Phi(-mu / sigma)``, from
the bilinearly upsampled GPIS mean and standard deviation: where the GPIS is
sure the edge is sharp, where it is not the edge fades over the width of the
uncertainty.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy import special

from mabgrasp.pictures import pyplot, save_figure


def blur_image(gpis, upsample: int = 8) -> np.ndarray:
    """Per-pixel probability of being inside, ``Phi(-mu / sigma)``.

    Parameters
    ----------
    gpis : GPIS
    upsample : int
        Pixels per grid cell.

    Returns
    -------
    (M * upsample, M * upsample) float64 in [0, 1]
    """
    import cv2

    m = gpis.grid_size
    size = m * upsample
    # Pixel centres in grid coordinates, so pixels line up with grid points.
    coords = (np.arange(size) + 0.5) / upsample - 0.5
    mx, my = np.meshgrid(coords, coords)
    mx = mx.astype(np.float32)
    my = my.astype(np.float32)
    mean = cv2.remap(gpis.mean.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    sd = cv2.remap(np.sqrt(np.maximum(gpis.var, 0)).astype(np.float32), mx, my,
                   cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    # A floor of a tenth of a cell keeps sure edges anti-aliased, not aliased.
    return special.ndtr(-mean / np.maximum(sd, 0.1))


def draw_blur(ax, gpis, upsample: int = 8) -> None:
    """Draw the GPIS-Blur image on a matplotlib axis in grid coordinates."""
    img = blur_image(gpis, upsample)
    m = gpis.grid_size
    ax.imshow(1.0 - img, cmap="gray", vmin=0, vmax=1, origin="upper",
              extent=(-0.5, m - 0.5, m - 0.5, -0.5), interpolation="bilinear")
    ax.set_xlim(-0.5, m - 0.5)
    ax.set_ylim(m - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])


#: Colours of grasps drawn together, in order (the first is the best or the truth).
GRASP_COLOURS = ("k", "tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple",
                 "tab:cyan", "tab:olive", "tab:pink", "tab:brown")


def draw_grasp(ax, grasp: dict, color: str = "tab:red", label: str | None = None,
               m: int | None = None, size: float = 1.0) -> None:
    """Draw one grasp: the axis between the jaws, jaw bars and contact points.

    Parameters
    ----------
    grasp : dict
        ``j1``, ``j2`` (jaw start points) and ``contacts`` (two points or None),
        as in :attr:`~mabgrasp.planning.planner.PlanResult.grasp` (or its ``pixel`` object).
    size : float
        Units per grid cell of the axis (1 for the workspace, the frame's scale
        for the input image), so the jaws look the same in both.
    """
    j1, j2 = np.asarray(grasp["j1"]), np.asarray(grasp["j2"])
    d = (j2 - j1) / max(np.linalg.norm(j2 - j1), 1e-12)
    perp = np.array([-d[1], d[0]])
    contacts = grasp.get("contacts")
    if contacts is not None:
        c1, c2 = np.asarray(contacts[0]), np.asarray(contacts[1])
        # Jaws drawn just outside the contacts: where the gripper closes.
        p1, p2 = c1 - 1.5 * size * d, c2 + 1.5 * size * d
    else:
        p1, p2 = j1, j2
    ext = 2.0 * size * d
    ax.plot([p1[0] - ext[0], p2[0] + ext[0]], [p1[1] - ext[1], p2[1] + ext[1]],
            color=color, lw=1.0, ls="--", label=label)
    for p in (p1, p2):
        a, b = p - 2.0 * size * perp, p + 2.0 * size * perp
        ax.plot([a[0], b[0]], [a[1], b[1]], color=color, lw=3.0, solid_capstyle="butt")
    if contacts is not None:
        ax.plot([c1[0], c2[0]], [c1[1], c2[1]], "o", color=color, ms=4)


def plot_gpis_blur(gpis, path: str | Path, grasps: Sequence[dict] | None = None,
                   labels: Sequence[str] | None = None, title: str | None = None,
                   upsample: int = 8) -> Path:
    """Save the GPIS-Blur picture, optionally with grasps drawn on it, as PNG.

    Parameters
    ----------
    gpis : GPIS
    path : str or Path
    grasps : sequence of dict, optional
        Grasps as in :func:`draw_grasp`.
    labels : sequence of str, optional
        Legend entries, one per grasp.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4, 4))
    draw_blur(ax, gpis, upsample)
    colors = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:cyan",
              "tab:olive", "tab:pink"]
    for i, g in enumerate(grasps or []):
        draw_grasp(ax, g, colors[i % len(colors)], labels[i] if labels else None)
    if labels:
        ax.legend(loc="lower left", fontsize=7, framealpha=0.8)
    if title:
        ax.set_title(title, fontsize=9)
    return save_figure(fig, path)


def plot_plan(problem, result, pixel: dict | None, shape_spec, path: str | Path,
              upsample: int = 8) -> Path:
    """The plan's picture: GPIS-Blur with the grasp, and the input image with it.

    Parameters
    ----------
    problem : GraspProblem
    result : PlanResult
    pixel : dict, optional
        The grasp in the input image's pixels (:func:`mabgrasp.planar.frames.grasp_in_image`);
        without it only the workspace panel is drawn.
    shape_spec : str or Path
        The shape as given (an image path or a built-in name), to show the input.
    path : str or Path
    """
    from mabgrasp.planar.shapes import source_image

    plt = pyplot()
    panels = 2 if pixel is not None else 1
    fig, axes = plt.subplots(1, panels, figsize=(4 * panels, 4), squeeze=False)
    ax = axes[0, 0]
    draw_blur(ax, problem.gpis, upsample)
    label = f"{result.policy}: P_F {result.p_f:.2f}"
    if result.grasp:
        draw_grasp(ax, result.grasp, "tab:red", label)
        ax.legend(loc="lower left", fontsize=7, framealpha=0.8)
    ax.set_title(f"{problem.shape.name}: workspace ({result.pulls} pulls)", fontsize=9)
    if pixel is not None:
        frame = problem.shape.frame
        ax = axes[0, 1]
        img = source_image(shape_spec)
        ax.imshow(img, cmap="gray", origin="upper", interpolation="nearest",
                  extent=(0, img.shape[1], img.shape[0], 0))
        draw_grasp(ax, pixel, "tab:red", size=frame.scale)
        ax.set_xlim(0, img.shape[1])
        ax.set_ylim(img.shape[0], 0)
        ax.set_title(f"input image ({img.shape[1]} x {img.shape[0]} px)", fontsize=9)
    return save_figure(fig, path)
