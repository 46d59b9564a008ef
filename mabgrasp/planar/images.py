"""Reading silhouette images, binarising them, and reducing large ones.

:func:`read_image` decodes a file once to a grey array, :func:`binarize`
finds its foreground whatever its polarity.

Large silhouettes are reduced before their distance transform.

A silhouette is placed on an ``M x M`` workspace (``M`` = 40 by default) by
resampling its signed distance, so a camera frame's tens of millions of pixels
carry no more of the shape than about a thousand on a side do: the distance
transform of a 10000 x 10000 mask alone takes seconds and gigabytes.
:func:`reduce_mask` keeps at most :data:`MAX_MASK_SIDE` pixels on the longest
side by averaging whole blocks of ``f x f`` pixels (``f`` an integer, so a
reduced pixel covers exactly ``f x f`` source pixels and results map back to
the source image exactly).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mabgrasp.errors import ShapeError

__all__ = ["MAX_MASK_SIDE", "binarize", "check_image", "read_image", "reduce_image",
           "reduce_mask", "to_uint8"]

#: Longest side, in pixels, of the mask whose distance transform is computed.
#: At the default workspace (M = 40, the object filling 90% of its half-width)
#: that is still ~20 mask pixels per workspace cell.
MAX_MASK_SIDE = 1024


def reduce_mask(mask: np.ndarray, max_side: int = MAX_MASK_SIDE) -> tuple[np.ndarray, int]:
    """``mask`` reduced by the smallest integer factor ``f`` that brings its longest
    side to at most ``max_side`` pixels, and ``f``.

    A reduced pixel is on the object when at least half of its ``f x f`` block is
    (the image is padded with background to a multiple of ``f``). Pixel ``(i, j)``
    of the result covers source pixels ``[f i, f (i + 1)) x [f j, f (j + 1))``,
    so a point ``u`` of the reduced image (corner origin) is ``f u`` in the source.

    Parameters
    ----------
    mask : (H, W) bool
    max_side : int

    Returns
    -------
    mask : (ceil(H / f), ceil(W / f)) bool
    f : int
        1 (and ``mask`` itself) when it is small enough already.
    """
    h, w = mask.shape
    f = -(-max(h, w) // int(max_side))
    if f <= 1:
        return mask, 1
    big = np.zeros((-(-h // f) * f, -(-w // f) * f), dtype=np.uint8)
    big[:h, :w] = mask
    big *= 255
    small = cv2.resize(big, (big.shape[1] // f, big.shape[0] // f),
                       interpolation=cv2.INTER_AREA)  # exact block means at an integer f
    return small >= 128, f


def reduce_image(img: np.ndarray, max_side: int = MAX_MASK_SIDE) -> tuple[np.ndarray, int]:
    """A grey image reduced as :func:`reduce_mask` reduces a mask (block means over
    ``f x f`` pixels, the edge replicated to a multiple of ``f``), and ``f``:
    binarising the reduced image costs what a small one does."""
    h, w = img.shape
    f = -(-max(h, w) // int(max_side))
    if f <= 1:
        return img, 1
    big = cv2.copyMakeBorder(img, 0, -(-h // f) * f - h, 0, -(-w // f) * f - w,
                             cv2.BORDER_REPLICATE)
    return cv2.resize(big, (big.shape[1] // f, big.shape[0] // f),
                      interpolation=cv2.INTER_AREA), f


def to_uint8(img: np.ndarray) -> np.ndarray:
    """``img`` stretched to the full 0..255 range as uint8 (truncating, as
    ``(img - min) * 255 / (max - min)``); ``img`` itself, not a float copy, when it
    is uint8 with that range already (a binary silhouette)."""
    a = np.asarray(img)
    lo, hi = a.min(), a.max()
    if a.dtype == np.uint8 and lo == 0 and hi == 255:
        return a
    return ((a.astype(np.float64) - float(lo)) * (255.0 / (float(hi) - float(lo)))).astype(
        np.uint8)


def read_image(path: str | Path) -> np.ndarray:
    """Read an image file as a 2-D grey-level array.

    PNG, BMP, PGM/PBM/PPM, JPEG and TIFF go through OpenCV; GIF (the MPEG-7 set)
    falls back to Pillow when the OpenCV build cannot decode it. An RGBA image
    whose colour channels are uniform gives its alpha channel (the shape is in
    the transparency); other colour images are converted to grey.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    (H, W) uint8 or uint16
    """
    p = Path(path)
    if p.is_dir():
        raise ShapeError(f"{p} is a folder, not an image file")
    if not p.is_file():
        raise ShapeError(f"shape file not found: {p}")
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED) if p.suffix.lower() in _ALPHA else None
    alpha = _alpha_mask(raw)
    if alpha is not None:
        return alpha
    # An 8-bit grey file decoded once (IMREAD_GRAYSCALE would decode it again).
    img = raw if raw is not None and raw.ndim == 2 and raw.dtype == np.uint8 else None
    del raw
    if img is None:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    if img is None and p.suffix.lower() == ".gif":
        try:
            from PIL import Image

            with Image.open(p) as im:
                img = np.asarray(im.convert("L"))
        except Exception:  # Pillow raises many types for a bad file
            img = None
    if img is None or img.ndim != 2 or img.size == 0:
        raise ShapeError(f"cannot read an image from {p}")
    return img


_ALPHA = (".png", ".tif", ".tiff", ".webp")


def _alpha_mask(raw: np.ndarray | None) -> np.ndarray | None:
    """The alpha channel of a decoded RGBA image whose colour channels are uniform.

    Such images (a cut-out on a transparent background, every pixel one colour)
    hold the shape only in alpha, and their grey levels are a single value.
    None for any other image.
    """
    if raw is None or raw.ndim != 3 or raw.shape[2] != 4:
        return None
    colour, alpha = raw[..., :3], raw[..., 3]
    if (colour == colour[0, 0]).all() and alpha.min() != alpha.max():
        return np.ascontiguousarray(alpha)
    return None


def check_image(path: str | Path) -> None:
    """Raise :class:`ShapeError` unless ``path`` is an image file that decodes.

    The job client calls it before uploading anything, so a mistyped argument
    (a token file, a config) never leaves the machine.
    """
    read_image(path)


def binarize(img: np.ndarray) -> np.ndarray:
    """Foreground mask of a silhouette image, whatever its polarity.

    The threshold is the midpoint of the grey range (Otsu for non-binary images).
    The polarity is decided by the border: the colour that covers most of the
    image border is background. Kimia-99 is white on black, MPEG-7 too, scans are
    often the reverse.

    Parameters
    ----------
    img : (H, W) array

    Returns
    -------
    (H, W) bool
        True on the object.
    """
    a = np.asarray(img)
    if a.ndim != 2:
        raise ShapeError(f"expected a 2-D image, got shape {a.shape}")
    lo, hi = float(a.min()), float(a.max())
    if hi == lo:
        raise ShapeError("the silhouette is empty: the image has a single grey level")
    a8 = to_uint8(a)  # no float copy: a camera frame is hundreds of MB as float64
    _, th = cv2.threshold(a8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    fg = th > 0
    border = np.concatenate([fg[0], fg[-1], fg[:, 0], fg[:, -1]])
    if border.mean() > 0.5:
        fg = ~fg
    return fg
