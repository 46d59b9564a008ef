"""The built-in procedural shapes: rasters drawn by code, no image files needed.

:func:`mabgrasp.planar.shapes.builtin_shape` places one in the workspace as it does
a loaded silhouette.
"""

from __future__ import annotations

import cv2
import numpy as np

#: Side, in pixels, of the canvas on which the built-in shapes are rasterised.
CANVAS = 512


def _polygon_mask(points: np.ndarray) -> np.ndarray:
    canvas = np.zeros((CANVAS, CANVAS), np.uint8)
    pts = np.round(points * CANVAS).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(canvas, [pts], 1, lineType=cv2.LINE_8)
    return canvas.astype(bool)


def _implicit_mask(f) -> np.ndarray:
    t = (np.arange(CANVAS) + 0.5) / CANVAS
    x, y = np.meshgrid(t, t)
    return f(x - 0.5, y - 0.5)


def _star(n: int = 5, r_out: float = 0.4, r_in: float = 0.18) -> np.ndarray:
    ang = np.pi / 2 + np.arange(2 * n) * np.pi / n
    r = np.where(np.arange(2 * n) % 2 == 0, r_out, r_in)
    return _polygon_mask(np.stack([0.5 + r * np.cos(ang), 0.5 - r * np.sin(ang)], axis=1))


def _fish() -> np.ndarray:
    body = _implicit_mask(lambda x, y: (x / 0.3) ** 2 + (y / 0.15) ** 2 < 1.0)
    tail = _polygon_mask(np.array([[0.72, 0.5], [0.92, 0.32], [0.92, 0.68]]))
    return body | tail


def builtin_masks() -> dict:
    """Name -> a function returning the shape's ``(512, 512)`` bool raster."""
    return {
        "disc": lambda: _implicit_mask(lambda x, y: x**2 + y**2 < 0.3**2),
        "ellipse": lambda: _implicit_mask(lambda x, y: (x / 0.38) ** 2 + (y / 0.2) ** 2 < 1.0),
        "box": lambda: _polygon_mask(np.array([[0.2, 0.3], [0.8, 0.3], [0.8, 0.7], [0.2, 0.7]])),
        "triangle": lambda: _polygon_mask(np.array([[0.5, 0.15], [0.85, 0.8], [0.15, 0.8]])),
        "star": _star,
        "ell": lambda: _polygon_mask(
            np.array([[0.2, 0.15], [0.45, 0.15], [0.45, 0.6], [0.8, 0.6], [0.8, 0.85], [0.2, 0.85]])
        ),
        "cross": lambda: _polygon_mask(
            np.array(
                [[0.4, 0.1], [0.6, 0.1], [0.6, 0.4], [0.9, 0.4], [0.9, 0.6], [0.6, 0.6],
                 [0.6, 0.9], [0.4, 0.9], [0.4, 0.6], [0.1, 0.6], [0.1, 0.4], [0.4, 0.4]]
            )
        ),
        "fish": _fish,
    }
