"""The code's shape standardisation."""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.errors import ConfigError
from mabgrasp.planar.shapes import builtin_shape
from mabgrasp.planar.standardise import ShapeConfig, principal_axis, standardise


def test_off_by_default_returns_the_shape():
    shape = builtin_shape("fish")
    assert standardise(shape, ShapeConfig()) is shape


def test_rotation_keeps_an_sdf_and_puts_the_major_axis_vertical():
    shape = builtin_shape("ellipse")
    out = standardise(shape, ShapeConfig(standardise=True, blur_sigma=0.0))
    gy, gx = np.gradient(out.sdf)
    band = np.abs(out.sdf) < 4
    # A rigid motion and a scale keep |grad SDF| = 1 (bilinear resampling: within 5%).
    assert abs(np.median(np.hypot(gx, gy)[band]) - 1.0) < 0.05
    ys, xs = np.nonzero(out.sdf < 0)
    assert np.ptp(ys) > 1.7 * np.ptp(xs)
    assert out.com.tolist() == [19.0, 19.0]


def test_principal_axis_sign_follows_matlab():
    pts = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 4.0], [3.0, 6.1]])
    a = principal_axis(pts)
    # On (row, col) = (y, x) data the largest component (y here) is positive.
    assert a[1] > 0 and abs(np.hypot(*a) - 1) < 1e-12


@pytest.mark.parametrize("kwargs", [{"fill": 0.0}, {"fill": 1.5}, {"blur_sigma": -1.0},
                                    {"standardise": "yes"}, {"blur_radius": 0.0}])
def test_bad_shape_config(kwargs):
    with pytest.raises(ConfigError):
        ShapeConfig(**kwargs)
