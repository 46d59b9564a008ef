"""Convex pieces of a silhouette (no engine needed): exact, convex, thin parts kept."""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.errors import ShapeError
from mabgrasp.physics.geometry import _cross, convex_pieces, outline, signed_area, triangulate


def _convex(p: np.ndarray) -> bool:
    turn = _cross(np.roll(p, 1, axis=0), p, np.roll(p, -1, axis=0))
    return bool(np.all(turn >= -1e-9))


# A body with a block on its right side (and a collinear vertex on its left edge).
MUG = np.array([[0, 0], [6, 0], [6, 1], [9, 1], [9, 6], [6, 6], [6, 7], [0, 7], [0, 0.5]], float)
# A C (a thin-walled handle, 1 unit thick), opening to the left.
HANDLE = np.array([[0, 0], [8, 0], [8, 6], [0, 6], [0, 5], [7, 5], [7, 1], [0, 1]], float)


@pytest.mark.parametrize("poly", [MUG, HANDLE])
def test_pieces_are_convex_and_tile_the_polygon(poly):
    pieces = convex_pieces(poly)
    assert all(_convex(p) for p in pieces)
    # Exact: the areas add up to the polygon's (a convex hull, or dropped
    # pieces, would not), so a thin handle survives.
    assert sum(signed_area(p) for p in pieces) == pytest.approx(signed_area(poly), abs=1e-9)
    # Merged: fewer pieces than triangles (Hertel-Mehlhorn removes diagonals).
    assert len(pieces) < len(triangulate(poly))


def test_thin_handle_is_not_filled_in():
    pieces = convex_pieces(HANDLE)
    # The handle's inside (the gap between its arms) is in no piece.
    gap = np.array([3.0, 3.0])
    for p in pieces:
        inside = np.all(_cross(p, np.roll(p, -1, axis=0), gap[None, :]) > 0)
        assert not inside


def test_outline_of_a_disc_sdf_is_round_and_counter_clockwise():
    m = 40
    ys, xs = np.mgrid[0:m, 0:m]
    sdf = np.hypot(xs - 19.5, ys - 19.5) - 10.0
    poly = outline(sdf, tolerance=0.2)
    assert signed_area(poly) > 0
    r = np.hypot(poly[:, 0] - 19.5, poly[:, 1] - 19.5)
    assert np.all(np.abs(r - 10.0) < 0.35)
    assert signed_area(poly) == pytest.approx(np.pi * 100, rel=0.03)


def test_outline_of_an_empty_sdf_is_refused():
    with pytest.raises(ShapeError):
        outline(np.ones((40, 40)))
