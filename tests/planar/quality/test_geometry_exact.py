"""Exact checks of the numpy contact geometry's helpers (survivors of mutmut on
``mabgrasp/planar/quality/geometry.py``, issue 26): bilinear interpolation is
exact on a plane and clamps at the grid's edges; the ray-box interval at and
beyond the box."""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.planar.quality.geometry import _bilinear, _box_interval

M = 9


def _plane() -> np.ndarray:
    y, x = np.mgrid[0:M, 0:M].astype(float)
    return 0.5 + 2.0 * x - 3.0 * y  # g[y, x]


def _value(x, y):
    return 0.5 + 2.0 * x - 3.0 * y


@pytest.mark.parametrize("x,y", [(0.0, 0.0), (3.25, 4.5), (M - 1.0, M - 1.0), (7.9, 0.1),
                                 (0.0, M - 1.0), (M - 1.0, 2.5)])
def test_bilinear_is_exact_on_a_plane_inside_the_grid(x, y):
    assert _bilinear(_plane(), x, y) == pytest.approx(_value(x, y), abs=1e-12)


@pytest.mark.parametrize("x,y,cx,cy", [(-2.0, 3.0, 0.0, 3.0), (M + 1.5, 3.0, M - 1.0, 3.0),
                                       (4.0, -0.5, 4.0, 0.0), (4.0, M + 3.0, 4.0, M - 1.0),
                                       (-1.0, M + 1.0, 0.0, M - 1.0)])
def test_bilinear_clamps_to_the_grid(x, y, cx, cy):
    assert _bilinear(_plane(), x, y) == pytest.approx(_value(cx, cy), abs=1e-12)


def test_bilinear_takes_arrays():
    x, y = np.array([0.5, -1.0, 8.0]), np.array([1.0, 2.0, 9.5])
    np.testing.assert_allclose(_bilinear(_plane(), x, y),
                               _value(np.clip(x, 0, M - 1), np.clip(y, 0, M - 1)), atol=1e-12)


def test_box_interval_along_the_axes_and_at_the_edges():
    hi = M - 1.0
    # Axis-parallel rays: inside the slab (edges included) or not at all.
    assert _box_interval(2.0, 0.0, 1.0, 0.0, hi) == (0.0, hi - 2.0)
    assert _box_interval(2.0, hi, 1.0, 0.0, hi) == (0.0, hi - 2.0)
    assert _box_interval(2.0, -0.1, 1.0, 0.0, hi) == (1.0, 0.0)
    assert _box_interval(2.0, hi + 0.1, 1.0, 0.0, hi) == (1.0, 0.0)
    assert _box_interval(-1.0, 3.0, 0.0, 1.0, hi) == (1.0, 0.0)
    # From outside: enters at the near face, leaves at the far one; behind: t0 = 0.
    assert _box_interval(-2.0, 3.0, 1.0, 0.0, hi) == (2.0, hi + 2.0)
    assert _box_interval(hi + 2.0, 3.0, -1.0, 0.0, hi) == (2.0, hi + 2.0)
    t0, t1 = _box_interval(-1.0, -1.0, 1.0, 1.0, hi)
    assert (t0, t1) == pytest.approx((1.0, hi + 1.0))
    # A direction of 1e-15 still counts as a direction.
    t0, t1 = _box_interval(2.0, -1.0, 1.0, 1e-15, hi)
    assert t0 == pytest.approx(1e15) and t1 == pytest.approx(hi - 2.0)


def test_bilinear_reproduces_every_node_of_a_curved_grid():
    """On the nodes the interpolant is the grid itself, the last row and column
    included (a plane cannot tell: extrapolating it from the wrong cell is exact)."""
    y, x = np.mgrid[0:M, 0:M].astype(float)
    g = x**2 + 0.5 * y**3
    np.testing.assert_allclose(_bilinear(g, x, y), g, atol=1e-12)
