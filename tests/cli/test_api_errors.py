"""Python API argument errors are mabgrasp exceptions that name the argument."""

from __future__ import annotations

import numpy as np
import pytest

import mabgrasp
from mabgrasp.errors import ConfigError, ShapeError


@pytest.mark.parametrize("paths, match", [(None, "paths must be a path"),
                                          ([], "paths names no object"),
                                          (5, "paths must be a path"),
                                          ([5], "paths: 5 is not a path")])
def test_plan_many_bad_paths(paths, match):
    with pytest.raises(ConfigError, match=match):
        list(mabgrasp.plan_many(paths))


def test_plan_unknown_keyword_names_it_not_an_internal_function():
    with pytest.raises(ConfigError, match="unknown argument 'bogus_kw'") as info:
        mabgrasp.plan("fish", bogus_kw=1)
    assert "build_problem" not in str(info.value)


@pytest.mark.parametrize("value", [1.5, True, 0, "10"])
def test_plan_max_pulls_must_be_a_positive_integer(value):
    with pytest.raises(ConfigError, match="max_pulls must be an integer >= 1"):
        mabgrasp.plan("fish", n_grasps=10, max_pulls=value)


def test_plan_max_pulls_integral_float_still_works():
    assert mabgrasp.plan("fish", n_grasps=10, max_pulls=20.0, grid_size=16).pulls == 20


@pytest.mark.parametrize("arr, match", [
    (np.zeros((64, 64)), r"the float64 array of shape \(64, 64\): the silhouette is empty"),
    (np.zeros((8, 8, 3), np.uint8), r"is not a silhouette: expected a 2-D"),
    (np.zeros((64, 64), bool), r"the bool array of shape \(64, 64\): the silhouette is empty"),
])
def test_plan_of_a_bad_array_says_what_is_wrong(arr, match):
    with pytest.raises(ShapeError, match=match) as info:
        mabgrasp.plan(arr)
    assert "[[" not in str(info.value)  # no repr of the array


def test_plan_of_a_mask_array_plans():
    from mabgrasp.planar.shapes import builtin_masks

    mask = builtin_masks()["fish"]()
    a = mabgrasp.plan(mask, n_grasps=20, max_pulls=50, grid_size=16)
    b = mabgrasp.plan(mask.astype(np.uint8) * 255, n_grasps=20, max_pulls=50, grid_size=16)
    assert a.best_arm == b.best_arm and a.pulls == 50
