"""The MATLAB code's shape standardisation, as an option on a placed :class:`Shape`.

The code (jeffmahler/GPIS ``standardize_tsdf.m``, ``warp_grid.m`` and
``tsdf_from_occupancy_grid.m``, commit 38a95ae) moved the centroid of the inside
points to the grid centre, rotated the surface points' principal axes onto the
grid axes (the major axis vertical), scaled the shape so that its farthest
surface point lay ``7/16 M`` from the centroid, and blurred the truncated SDF
with a 7 x 7 Gaussian of sigma 2 on its 80-cell grid (sigma 1 and a radius of
1.5 cells on the 40-cell one).

Here that is done on the ``M x M`` SDF of an already placed shape, by bilinear
resampling (a rigid motion and a uniform scale keep an SDF an SDF, times the
scale); points that map off the grid take the border value plus their distance
beyond it, as :func:`mabgrasp.planar.shapes.shape_from_mask` does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from mabgrasp.errors import ConfigError, check_bool, check_real
from mabgrasp.planar.shapes import Shape


@dataclass(frozen=True)
class ShapeConfig:
    """How a placed shape is standardised (all off by default).

    Parameters
    ----------
    standardise : bool
        Apply the code's standardisation (centre, principal axes, scale, blur).
    fill : float
        The farthest surface point ends ``fill * M / 2`` from the centroid, in
        (0, 1] (the code: 7/16 M, so 0.875).
    center_offset : float
        The centroid goes to ``(M - 1) / 2 + center_offset`` on both axes. The
        code's centre ``M/2`` of its 80-grid is 0-based ``M/2 - 1`` on the
        40-grid it sampled (``-0.5``), the frame of its block occlusion and its
        candidates' mean.
    blur_sigma : float
        Gaussian blur of the SDF, in cells; 0 = none (the code: 1).
    blur_radius : float
        Kernel radius in units of ``blur_sigma`` (the code's 7 x 7 at sigma 2: 1.5).
    """

    standardise: bool = False
    fill: float = 0.875
    center_offset: float = -0.5
    blur_sigma: float = 1.0
    blur_radius: float = 1.5

    def __post_init__(self) -> None:
        check_bool("standardise", self.standardise)
        for name, low, high, low_open in (("fill", 0.0, 1.0, True),
                                          ("center_offset", None, None, False),
                                          ("blur_sigma", 0.0, None, False),
                                          ("blur_radius", 0.0, None, True)):
            object.__setattr__(self, name, check_real(name, getattr(self, name), low, high,
                                                      low_open=low_open))


def principal_axis(points: np.ndarray) -> np.ndarray:
    """Unit major axis ``(x, y)`` of ``(n, 2)`` points, signed as MATLAB's ``pca``
    signs it on ``(row, col)`` data (its largest-magnitude component positive)."""
    centred = points - points.mean(axis=0)
    w, v = np.linalg.eigh(centred.T @ centred)
    axis = v[:, int(np.argmax(w))]
    rc = axis[::-1]
    if rc[int(np.argmax(np.abs(rc)))] < 0:
        axis = -axis
    return axis


def standardise(shape: Shape, config: ShapeConfig) -> Shape:
    """``shape`` standardised as the code did (unchanged when ``config.standardise``
    is false).

    Parameters
    ----------
    shape : Shape
    config : ShapeConfig

    Returns
    -------
    Shape
        Same grid; ``com`` is the new centroid.
    """
    if not config.standardise:
        return shape
    sdf = shape.sdf
    m = sdf.shape[0]
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    inside = sdf < 0
    # Surface points: inside cells next to an outside one (compute_tsdf_surface.m).
    outside_near = ndimage.binary_dilation(~inside, structure=np.ones((3, 3), bool))
    surf = inside & outside_near
    if not surf.any():
        raise ConfigError(f"{shape.name}: no surface to standardise on this grid")
    c = np.array([gx[inside].mean(), gy[inside].mean()])
    sp = np.stack([gx[surf], gy[surf]], axis=1)
    p1 = principal_axis(sp)
    p2 = np.array([-p1[1], p1[0]])
    # Forward map g = centre + s R (x - c), R's rows p2 and -p1 (warp_grid.m):
    # the major axis ends up along -y.
    rot = np.stack([p2, -p1])
    scale = config.fill * m / 2.0 / float(np.hypot(*(sp - c).T).max())
    centre = (m - 1) / 2.0 + config.center_offset
    g = np.stack([gx.ravel() - centre, gy.ravel() - centre])
    src = c[:, None] + rot.T @ g / scale
    sx, sy = src
    val = ndimage.map_coordinates(sdf, [sy, sx], order=1, mode="nearest")
    over = np.hypot(np.maximum(0.0, np.maximum(-sx, sx - (m - 1))),
                    np.maximum(0.0, np.maximum(-sy, sy - (m - 1))))
    new = ((val + over) * scale).reshape(m, m)
    if config.blur_sigma > 0:
        new = ndimage.gaussian_filter(new, config.blur_sigma, mode="nearest",
                                      truncate=config.blur_radius)
    if not (new < 0).any():
        raise ConfigError(f"{shape.name}: the object vanished when standardised")
    frame = None if shape.frame is None else shape.frame.then_grid_map(c, rot, scale, centre)
    return dataclasses.replace(shape, sdf=new, com=np.array([centre, centre]),
                               scale=shape.scale / scale, frame=frame)
