"""The shared parameter checks of :mod:`mabgrasp.errors`."""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.errors import ConfigError, check_int, check_positive, one_line


@pytest.mark.parametrize("value, expected", [
    (3, 3), (np.int64(4), 4), (np.uint16(7), 7), (5.0, 5), (np.float32(6.0), 6), (1, 1),
])
def test_check_int_accepts_integers_and_integral_floats(value, expected):
    out = check_int("n", value, 1)
    assert out == expected and type(out) is int


@pytest.mark.parametrize("value", [
    True, False, np.bool_(True), 1.5, "3", None, float("nan"), float("inf"), 0, -2,
    np.array([1, 2]),
])
def test_check_int_rejects_everything_else_with_a_config_error(value):
    with pytest.raises(ConfigError, match=r"^n must be an integer >= 1, got ") as info:
        check_int("n", value, 1)
    assert isinstance(info.value, ValueError)


def test_check_int_without_a_bound_takes_negative_values():
    assert check_int("seed", -5) == -5
    with pytest.raises(ConfigError, match="seed must be an integer, got 0.5"):
        check_int("seed", 0.5)


def test_the_checks_are_used_by_the_configs():
    from mabgrasp.bandits.posterior import BetaPosterior
    from mabgrasp.distributed.settings import DistributedConfig

    cfg = DistributedConfig(workers=2.0, sub_batch=np.int64(8))
    assert type(cfg.workers) is int and type(cfg.sub_batch) is int
    with pytest.raises(ConfigError, match="n_arms must be an integer >= 1"):
        BetaPosterior(True)


def test_check_positive_and_one_line():
    check_positive("sigma", 0.5)
    check_positive("sigma", 0, allow_zero=True)
    with pytest.raises(ConfigError, match="sigma must be > 0"):
        check_positive("sigma", 0)
    assert one_line("a\n  b\tc", 100) == "a b c"
    assert one_line("x" * 50, 10) == "xxxxxxx..."


def test_check_bool_takes_only_booleans():
    from mabgrasp.errors import check_bool

    assert check_bool("crn", True) is True and check_bool("crn", False) is False
    for bad in (1, 0, "true", None, np.bool_(True)):
        with pytest.raises(ConfigError, match="crn must be true or false"):
            check_bool("crn", bad)


def test_gpis_truncation_takes_inf_but_no_other_non_finite_value():
    import math

    from mabgrasp.planar.gpis import GPISConfig

    assert GPISConfig(truncation=math.inf).truncation == math.inf
    assert GPISConfig(truncation=3).truncation == 3.0
    for bad in (math.nan, -math.inf, 0.0, -1.0, True, "3"):
        with pytest.raises(ConfigError, match="truncation"):
            GPISConfig(truncation=bad)
