"""Silhouettes: loading, cleaning, placing in the workspace, signed distance fields.

The first stage of the pipeline: an image of a planar object becomes a
:class:`Shape` on an ``M x M`` grid (``M = 40`` by default, the paper's occupancy
grid) with its true signed distance field (negative inside, positive outside, in
grid cells) and centre of mass. Grid point ``(x, y)`` is ``sdf[y, x]``: ``x`` is
the column, ``y`` the row.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mabgrasp.errors import ConfigError, DatasetError, ShapeError, check_int
from mabgrasp.planar.builtin_shapes import builtin_masks

# read_image, check_image and binarize live in images.py; importable from here as before.
from mabgrasp.planar.formats import IMAGE_SUFFIXES as _IMAGE_SUFFIXES
from mabgrasp.planar.formats import dataset_order, parse_label
from mabgrasp.planar.images import binarize as binarize
from mabgrasp.planar.images import check_image as check_image
from mabgrasp.planar.images import read_image as read_image
from mabgrasp.planar.images import reduce_image, reduce_mask

#: Smallest grid on which a grasp problem makes sense.
MIN_GRID = 8

#: Fraction of the half-width that the object's farthest point from its centre of
#: mass is scaled to, so that pose perturbations rarely push it off the grid.
DEFAULT_FILL = 0.85



@dataclass(frozen=True)
class ImageFrame:
    """Where the workspace grid sits in the source image: a uniform scaling and a shift.

    :func:`shape_from_mask` pads the image, crops it to the largest piece, puts the
    centre of mass at the grid centre and scales the farthest point to
    ``fill * M / 2`` cells; this records that map so results can be carried back.
    Image coordinates are pixels with the origin at the image's top-left corner,
    ``x`` to the right and ``y`` down (pixel ``(col, row)`` covers
    ``[col, col + 1) x [row, row + 1)``); grid coordinates are ``(x, y)`` with
    ``sdf[y, x]``. Both frames have ``y`` down. A protocol that turns the shape
    onto its principal axes (:mod:`mabgrasp.planar.standardise`) composes its rotation
    into ``rotation``.

    Attributes
    ----------
    origin : (float, float)
        Image point of the grid point ``(centre, centre)``, in pixels.
    centre : float
        Grid coordinate of the workspace centre, ``(M - 1) / 2``.
    scale : float
        Image pixels per grid cell.
    width, height : int
        Size of the source image in pixels.
    rotation : 2x2 nested tuple of float
        Orthonormal matrix ``R`` of the map: an image point is
        ``origin + scale R (p - centre)``. The identity unless the shape was
        turned onto its principal axes.
    """

    origin: tuple[float, float]
    centre: float
    scale: float
    width: int
    height: int
    rotation: tuple = ((1.0, 0.0), (0.0, 1.0))

    def to_image(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) grid points -> (..., 2) image points in pixels."""
        p = np.asarray(points, dtype=np.float64)
        r = np.asarray(self.rotation, dtype=np.float64)
        return np.asarray(self.origin) + ((p - self.centre) @ r.T) * self.scale

    def to_grid(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) image points in pixels -> (..., 2) grid points (the inverse)."""
        p = np.asarray(points, dtype=np.float64)
        r = np.asarray(self.rotation, dtype=np.float64)
        return ((p - np.asarray(self.origin)) / self.scale) @ r + self.centre

    def then_grid_map(self, c: np.ndarray, rot: np.ndarray, scale: float,
                      centre: float) -> ImageFrame:
        """The frame after the grid itself is remapped: new grid point ``g`` shows
        old grid point ``c + rot^T (g - centre) / scale`` (``rot`` orthonormal)."""
        r_old = np.asarray(self.rotation, dtype=np.float64)
        origin = self.to_image(np.asarray(c, dtype=np.float64))
        r_new = r_old @ np.asarray(rot, dtype=np.float64).T
        return ImageFrame(origin=(float(origin[0]), float(origin[1])), centre=float(centre),
                          scale=self.scale / float(scale), width=self.width,
                          height=self.height,
                          rotation=tuple(tuple(float(x) for x in row) for row in r_new))


@dataclass(frozen=True)
class Shape:
    """A silhouette placed in the ``M x M`` workspace.

    Attributes
    ----------
    name : str
        File stem or built-in name.
    label : str
        Class label (from the file name for datasets, the name for built-ins).
    sdf : (M, M) float64
        True signed distance, in cells, at each grid point; ``< 0`` inside.
    com : (2,) float64
        Centre of mass ``(x, y)`` in grid coordinates.
    scale : float
        Source pixels per grid cell.
    frame : ImageFrame, optional
        The grid's place in the source image (None for shapes built otherwise).
    """

    name: str
    label: str
    sdf: np.ndarray = field(repr=False)
    com: np.ndarray = field(repr=False)
    scale: float = 1.0
    frame: ImageFrame | None = field(default=None, repr=False)

    @property
    def grid_size(self) -> int:
        return int(self.sdf.shape[0])

    @property
    def mask(self) -> np.ndarray:
        """(M, M) bool: grid points inside the object."""
        return self.sdf < 0


def _check_grid(grid_size: int) -> int:
    return check_int("grid_size", grid_size, MIN_GRID)


def largest_component(mask: np.ndarray, name: str = "shape") -> np.ndarray:
    """Keep the largest 8-connected component, warning when others are dropped.

    Holes inside the kept component are kept as they are: they do not change
    where the jaws meet the outer boundary.
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        raise ShapeError(f"{name}: the silhouette is empty (no foreground pixels)")
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = 1 + int(np.argmax(areas))
    if n > 2:
        dropped = int(areas.sum() - areas[keep - 1])
        warnings.warn(
            f"{name}: kept the largest of {n - 1} connected pieces, dropped {dropped} pixels",
            stacklevel=3,
        )
    return labels == keep


def _signed_distance_pixels(mask: np.ndarray) -> np.ndarray:
    """Euclidean signed distance in pixels, the boundary halfway between pixels."""
    inside = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    outside = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where(mask, 0.5 - inside, outside - 0.5).astype(np.float64)


def shape_from_mask(
    mask: np.ndarray,
    *,
    grid_size: int = 40,
    name: str = "shape",
    label: str | None = None,
    fill: float = DEFAULT_FILL,
    block: int = 1,
    source_size: tuple[int, int] | None = None,
) -> Shape:
    """Clean a foreground mask and place it in the ``M x M`` workspace.

    A mask over :data:`~mabgrasp.planar.images.MAX_MASK_SIDE` (1024) pixels on a
    side is first reduced by an integer factor to at most that (the frame
    still maps to the source image's pixels). The mask is padded (objects
    touching the border are common in Kimia-99), reduced to its largest
    component, its signed distance computed and resampled so that the centre
    of mass sits at the grid centre and the farthest object point lies
    ``fill * M / 2`` cells away.

    Parameters
    ----------
    mask : (H, W) bool
    grid_size : int
        ``M >= 8``.
    name, label : str
    fill : float
        In (0, 1].
    block, source_size : int, (int, int), optional
        ``mask`` is already reduced by the factor ``block`` from a source image of
        ``source_size`` (height, width) pixels (:func:`load_shape` reduces the
        grey image before binarising it); the frame maps to the source's pixels.

    Returns
    -------
    Shape
    """
    m_grid = _check_grid(grid_size)
    if not 0.0 < fill <= 1.0:
        raise ConfigError(f"fill must be in (0, 1], got {fill!r}")
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2:
        raise ShapeError(f"{name}: expected a 2-D mask, got shape {mask.shape}")
    height0, width0 = source_size or mask.shape
    mask, f = reduce_mask(mask)
    f *= int(block)
    frac = float(mask.mean())
    if frac == 0.0:
        raise ShapeError(f"{name}: the silhouette is empty (no foreground pixels)")
    if frac > 0.98:
        raise ShapeError(f"{name}: the silhouette fills the frame; no background to grasp from")
    pad = max(4, int(0.05 * max(mask.shape)))
    mask = np.pad(mask, pad, constant_values=False)
    mask = largest_component(mask, name)
    ys, xs = np.nonzero(mask)
    cx, cy = float(xs.mean()), float(ys.mean())
    r_max = float(np.sqrt((xs - cx) ** 2 + (ys - cy) ** 2).max()) + 0.5
    if r_max < 2.0:
        raise ShapeError(f"{name}: the silhouette is too small ({xs.size} pixels)")
    sdf_px = _signed_distance_pixels(mask)
    scale = r_max / (fill * m_grid / 2.0)
    centre = (m_grid - 1) / 2.0
    gx, gy = np.meshgrid(np.arange(m_grid, dtype=np.float64), np.arange(m_grid, dtype=np.float64))
    map_x = (cx + (gx - centre) * scale).astype(np.float32)
    map_y = (cy + (gy - centre) * scale).astype(np.float32)
    # Points that map outside the padded image are background; extrapolate
    # their distance from the nearest border value plus the offset.
    sampled = cv2.remap(
        sdf_px.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    ).astype(np.float64)
    h, w = mask.shape
    over = np.hypot(
        np.maximum(0.0, np.maximum(-map_x, map_x - (w - 1))),
        np.maximum(0.0, np.maximum(-map_y, map_y - (h - 1))),
    )
    sdf = (sampled + over) / scale
    if not (sdf < 0).any():
        raise ShapeError(f"{name}: the object vanished at grid size {m_grid}")
    com = np.array([centre, centre])
    # Padded pixel indices -> corner-origin image coordinates: undo the pad, and
    # pixel index i is the centre i + 0.5 of its pixel.
    # A reduced pixel covers f x f source pixels: reduced point u is source f u.
    frame = ImageFrame(origin=((cx - pad + 0.5) * f, (cy - pad + 0.5) * f), centre=centre,
                       scale=scale * f, width=int(width0), height=int(height0))
    return Shape(name=name, label=name if label is None else label, sdf=sdf, com=com,
                 scale=scale * f, frame=frame)


def load_shape(path: str | Path, *, grid_size: int = 40, label: str | None = None) -> Shape:
    """Load a silhouette image file as a :class:`Shape`.

    Parameters
    ----------
    path : str or Path
        PNG, GIF, BMP, PGM, ... of a single object, either polarity.
    grid_size : int
        Workspace size ``M``.
    label : str, optional
        Class label; parsed from the file name when omitted.
    """
    p = Path(path)
    img = read_image(p)
    size = img.shape
    img, block = reduce_image(img)  # a camera frame binarised at ~1000 pixels a side
    if label is None:
        label = parse_label(p.name) or p.stem
    return shape_from_mask(binarize(img), grid_size=grid_size, name=p.stem, label=label,
                           block=block, source_size=size)


def dataset_files(folder: str | Path) -> list[Path]:
    """Image files of a dataset folder, sorted by (label, number, name)."""
    d = Path(folder)
    if not d.is_dir():
        raise DatasetError(f"dataset folder not found: {d}")
    files = [p for p in d.iterdir() if p.is_file() and p.suffix.lower() in _IMAGE_SUFFIXES]
    if not files:
        raise DatasetError(f"no image files in {d}")
    return dataset_order(files)


def load_dataset(folder: str | Path, *, grid_size: int = 40) -> list[Shape]:
    """Load every silhouette in a folder, with class labels from the file names.

    Understands the Brown/Kimia-99 naming (``trainimage<class>_<n>.png``) and the
    MPEG-7 CE-Shape-1 naming (``<class>-<n>.gif``); other names get their stem as
    label. Warnings about dropped pieces are emitted per file.
    """
    return [load_shape(p, grid_size=grid_size) for p in dataset_files(folder)]


def builtin_names() -> list[str]:
    """Names of the built-in procedural shapes (no image files needed)."""
    return list(builtin_masks())


def builtin_shape(name: str, *, grid_size: int = 40) -> Shape:
    """A built-in procedural shape, generated by code.

    Parameters
    ----------
    name : str
        One of :func:`builtin_names`.
    grid_size : int
        Workspace size ``M``.
    """
    makers = builtin_masks()
    if name not in makers:
        raise ShapeError(f"unknown built-in shape {name!r}; choose from {', '.join(makers)}")
    return shape_from_mask(makers[name](), grid_size=grid_size, name=name, label=name)


def source_image(spec: str | Path) -> np.ndarray:
    """The input picture of a SHAPE argument: the image file as read, or the
    built-in shape's raster (white object on black), for drawing results on it.

    Returns
    -------
    (H, W) array
    """
    s = str(spec)
    if s in builtin_masks():
        return builtin_masks()[s]().astype(np.uint8) * 255
    return read_image(s)


def resolve_shape(spec: str | Path | np.ndarray, *, grid_size: int = 40) -> Shape:
    """A built-in name or an image path, as the CLI's SHAPE argument, or a 2-D
    array: a boolean mask (True on the object) or a grey image (binarised)."""
    if isinstance(spec, np.ndarray):
        what = f"the {spec.dtype} array of shape {spec.shape}"
        if spec.ndim != 2:
            raise ShapeError(f"{what} is not a silhouette: expected a 2-D (H, W) array")
        try:
            mask = spec if spec.dtype == bool else binarize(spec)
            return shape_from_mask(mask, grid_size=grid_size, name="array")
        except ShapeError as exc:
            raise ShapeError(f"{what}: {str(exc).removeprefix('array: ')}") from None
    if not isinstance(spec, str | os.PathLike):
        raise ShapeError(f"a shape is a built-in name, an image path or a 2-D array, "
                         f"got {type(spec).__name__}")
    s = str(spec)
    if s in builtin_masks():
        return builtin_shape(s, grid_size=grid_size)
    p = Path(s)
    if not p.exists():
        raise ShapeError(
            f"{s!r} is neither a built-in shape ({', '.join(builtin_names())}) nor an existing file"
        )
    if p.is_dir():
        n = len(dataset_files(p))  # DatasetError "no image files in ..." when empty
        raise ShapeError(f"{p} is a folder of {n} images, not one shape; plan them one by one "
                         "(mabgrasp.load_dataset) or with the CLI's folder mode")
    return load_shape(p, grid_size=grid_size)
