"""A simulated depth camera: which part of the mesh's surface it sees.

A pinhole camera looks at the mesh's bounding-box centre from a viewpoint given
by azimuth and elevation (about +z) and distance; triangles are rasterised into
a depth buffer (nearest surface wins, depth interpolated as ``1/z``, exact for
a pinhole). Every pixel that sees the mesh back-projects to one observed
surface point. Surface the camera does not see (the back, self-occlusion) has
no observed point near it, which is what the shape field's variance reads
(:mod:`mabgrasp.mesh.field`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["camera_pose", "observed_points"]


def camera_pose(
    center: np.ndarray, azimuth_deg: float, elevation_deg: float, distance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and world-to-camera rotation (rows: right, down, forward).

    Returns
    -------
    eye : (3,) float64
    rot : (3, 3) float64
    """
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    eye = np.asarray(center, float) + distance * direction
    fwd = -direction
    up = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    return eye, np.stack([right, down, fwd])


@numba.njit(cache=True)
def _zbuffer(cam_tri, f, w, h):
    """Depth buffer (``inf`` where empty) of triangles in camera coordinates."""
    depth = np.full((h, w), np.inf)
    cx, cy = 0.5 * (w - 1), 0.5 * (h - 1)
    for t in range(cam_tri.shape[0]):
        tri = cam_tri[t]
        if tri[0, 2] <= 1e-6 or tri[1, 2] <= 1e-6 or tri[2, 2] <= 1e-6:
            continue
        us = np.empty(3)
        vs = np.empty(3)
        iz = np.empty(3)
        for q in range(3):
            iz[q] = 1.0 / tri[q, 2]
            us[q] = cx + f * tri[q, 0] * iz[q]
            vs[q] = cy + f * tri[q, 1] * iz[q]
        area = (us[1] - us[0]) * (vs[2] - vs[0]) - (us[2] - us[0]) * (vs[1] - vs[0])
        if area == 0.0:
            continue
        x0 = max(int(math.ceil(min(us[0], us[1], us[2]))), 0)
        x1 = min(int(math.floor(max(us[0], us[1], us[2]))), w - 1)
        y0 = max(int(math.ceil(min(vs[0], vs[1], vs[2]))), 0)
        y1 = min(int(math.floor(max(vs[0], vs[1], vs[2]))), h - 1)
        for y in range(y0, y1 + 1):
            for x in range(x0, x1 + 1):
                b0 = ((us[1] - x) * (vs[2] - y) - (us[2] - x) * (vs[1] - y)) / area
                b1 = ((us[2] - x) * (vs[0] - y) - (us[0] - x) * (vs[2] - y)) / area
                b2 = 1.0 - b0 - b1
                if b0 < 0.0 or b1 < 0.0 or b2 < 0.0:
                    continue
                z = 1.0 / (b0 * iz[0] + b1 * iz[1] + b2 * iz[2])
                if z < depth[y, x]:
                    depth[y, x] = z
    return depth


def observed_points(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    azimuth: float,
    elevation: float,
    distance: float,
    fov: float,
    pixels: int,
) -> np.ndarray:
    """The surface points a depth camera sees, in the mesh frame.

    Parameters
    ----------
    vertices : (V, 3) float64
        Mesh vertices (m).
    faces : (F, 3) int64
    azimuth, elevation : float
        Viewpoint about the bounding-box centre (deg).
    distance : float
        From the centre (m).
    fov : float
        Vertical field of view (deg).
    pixels : int
        Image width; the height is ``3/4`` of it.

    Returns
    -------
    (P, 3) float64
        One point per pixel that sees the mesh.
    """
    center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    eye, rot = camera_pose(center, azimuth, elevation, distance)
    cam = (vertices - eye) @ rot.T
    w, h = int(pixels), max(1, int(pixels) * 3 // 4)
    f = 0.5 * h / math.tan(math.radians(fov) / 2.0)
    depth = _zbuffer(np.ascontiguousarray(cam[faces]), f, w, h)
    ys, xs = np.nonzero(np.isfinite(depth))
    z = depth[ys, xs]
    pc = np.stack([(xs - 0.5 * (w - 1)) * z / f, (ys - 0.5 * (h - 1)) * z / f, z], axis=1)
    return pc @ rot + eye
