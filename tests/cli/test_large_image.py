"""A camera-sized silhouette is reduced before its distance transform, and its
grasp still maps to the source image's pixels."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import mabgrasp.planar.shapes as shapes
from mabgrasp.planar.images import MAX_MASK_SIDE, reduce_mask


def _draw(side: int, path) -> None:
    img = np.zeros((side, side), np.uint8)
    cv2.ellipse(img, (side // 2, side // 2), (int(side * 0.35), int(side * 0.2)), 30, 0, 360,
                255, -1)
    cv2.imwrite(str(path), img)


def test_reduce_mask_keeps_at_most_max_side_by_an_integer_factor():
    mask = np.zeros((3000, 2050), bool)
    mask[100:2900, 200:1800] = True
    small, f = reduce_mask(mask)
    assert f == 3 and small.shape == (1000, 684) and max(small.shape) <= MAX_MASK_SIDE
    # Block (i, j) covers source [3i, 3i + 3): the box's corners land on blocks.
    ys, xs = np.nonzero(small)
    assert (ys.min(), ys.max(), xs.min(), xs.max()) == (33, 966, 67, 599)
    same, one = reduce_mask(mask[:1000, :1000])
    assert one == 1 and np.array_equal(same, mask[:1000, :1000])


def test_a_large_image_is_reduced_before_the_distance_transform(tmp_path, monkeypatch):
    seen = []
    real = shapes._signed_distance_pixels

    def spy(mask):
        seen.append(mask.shape)
        return real(mask)

    monkeypatch.setattr(shapes, "_signed_distance_pixels", spy)
    _draw(4096, tmp_path / "big.png")
    big = shapes.load_shape(tmp_path / "big.png")
    (shape,) = seen
    pad = max(4, int(0.05 * MAX_MASK_SIDE))
    assert max(shape) <= MAX_MASK_SIDE + 2 * pad, shape
    # The frame is the source image's: the same drawing at 1024 pixels maps to
    # a quarter of the coordinates.
    _draw(1024, tmp_path / "small.png")
    small = shapes.load_shape(tmp_path / "small.png")
    assert (big.frame.width, big.frame.height) == (4096, 4096)
    assert big.frame.scale == pytest.approx(4 * small.frame.scale, rel=0.01)
    assert np.allclose(big.frame.origin, 4 * np.asarray(small.frame.origin), atol=4.0)
    # And the shape itself is the same to within a fraction of a cell.
    assert np.abs(big.sdf - small.sdf).max() < 0.2
