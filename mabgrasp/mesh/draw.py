"""A headless matplotlib picture of a mesh and some of its grasps."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["draw_model", "save_png"]

#: Faces drawn at most (a random subset of larger meshes; the picture is a sketch).
MAX_FACES = 4000


def draw_model(model, ax: Any, arms: list[int], labels: list[str] | None = None) -> Any:
    """Draw ``model``'s mesh and the grasps ``arms`` (best first, the first in red).

    ``ax`` is a matplotlib axes; a 2D one is replaced in its figure by a 3D axes
    at the same place. Each grasp is drawn as its two jaws' contacts joined by
    the closing line and the approach as a short stroke back from the centre.

    Returns
    -------
    The 3D axes drawn on.
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if not hasattr(ax, "zaxis"):
        fig = ax.figure
        pos = ax.get_position()
        ax.remove()
        ax = fig.add_axes(pos, projection="3d")
    mesh = model.mesh
    faces = mesh.faces
    if faces.shape[0] > MAX_FACES:
        pick = np.random.default_rng(0).choice(faces.shape[0], MAX_FACES, replace=False)
        faces = faces[pick]
    poly = Poly3DCollection(mesh.vertices[faces], alpha=0.25, facecolor="0.6", edgecolor="none")
    ax.add_collection3d(poly)
    cand = model.candidates
    for rank, k in enumerate(arms):
        col = "tab:red" if rank == 0 else "tab:blue"
        p = cand.contacts[k]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=col, lw=2 if rank == 0 else 1,
                label=labels[rank] if labels is not None else None)
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], color=col, s=10)
        c = cand.centers[k]
        tail = c - model.gripper.finger_length * cand.approaches[k]
        ax.plot([c[0], tail[0]], [c[1], tail[1]], [c[2], tail[2]], color=col, lw=0.8, ls="--")
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    mid, r = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())
    ax.set_xlim(mid[0] - r, mid[0] + r)
    ax.set_ylim(mid[1] - r, mid[1] + r)
    ax.set_zlim(mid[2] - r, mid[2] + r)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{mesh.name}: {len(arms)} grasp(s)")
    if labels is not None:
        ax.legend(fontsize=7, loc="upper left")
    return ax


def save_png(model, path: str, arms: list[int]) -> None:
    """Render ``model`` with ``arms`` to a PNG file, headless (Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 6))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    draw_model(model, ax, arms)
    fig.savefig(path, dpi=100)
