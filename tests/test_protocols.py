"""The named protocols."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mabgrasp.errors import ConfigError
from mabgrasp.protocols import PROTOCOL_NAMES, Protocol, get_protocol


def test_unknown_protocol_lists_the_valid_ones():
    with pytest.raises(ConfigError, match="stated, original"):
        get_protocol("paper")


def test_stated_is_the_defaults():
    from mabgrasp.gpis import GPISConfig
    from mabgrasp.grasps import CandidateConfig
    from mabgrasp.observation import ObservationConfig
    from mabgrasp.uncertainty import Uncertainty

    p = get_protocol("stated")
    assert (p.observation, p.gpis, p.candidates, p.uncertainty) == (
        ObservationConfig(), GPISConfig(), CandidateConfig(), Uncertainty())
    assert p.experiment.init_pulls == 0 and p.truth.source == "fresh"


def test_original_is_the_code():
    p = get_protocol("original")
    assert p.observation.model == "quadtree" and p.observation.block == (12.0, 38.5)
    assert p.gpis.prior == "zero" and p.gpis.truncation == 5.0
    assert p.gpis.length_scale == pytest.approx(math.exp(2) / 2)
    assert p.gpis.signal_var == 0.25
    assert p.candidates.shared and p.candidates.diagonal and p.candidates.center_sd == 5.0
    u = p.uncertainty
    assert u.sigma_psi == 0 and u.sigma_y == 0
    assert u.sigma_t == 1.0 and u.sigma_phi == pytest.approx(math.sqrt(0.03))
    assert (u.friction, u.mu_low, u.mu_high) == ("uniform", 0.5, 0.9)
    assert u.pose_cov == ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.03))
    assert p.sampling.table_samples == 1000 and p.sampling.crn
    assert p.truth.source == "table"
    e = p.experiment
    assert (e.horizon, e.init_pulls, e.prune_period, e.prune_fraction) == (40_000, 1, 1500, 0.1)


def test_protocols_are_frozen_and_validated():
    p = get_protocol("original")
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.name = "x"
    with pytest.raises(ConfigError, match="observation"):
        Protocol(name="bad", observation="quadtree")
    assert get_protocol(p) is p
    assert set(PROTOCOL_NAMES) == {"stated", "original"}
