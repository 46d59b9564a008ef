"""The named protocols."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mabgrasp.config.presets import PROTOCOL_NAMES, Protocol, get_protocol
from mabgrasp.errors import ConfigError


def test_unknown_protocol_lists_the_valid_ones():
    with pytest.raises(ConfigError, match="stated, original"):
        get_protocol("paper")


def test_stated_is_the_defaults():
    from mabgrasp.planar.gpis import GPISConfig
    from mabgrasp.planar.grasps import CandidateConfig
    from mabgrasp.planar.observation import ObservationConfig
    from mabgrasp.planar.uncertainty import Uncertainty

    p = get_protocol("stated")
    assert (p.observation, p.gpis, p.candidates, p.uncertainty) == (
        ObservationConfig(), GPISConfig(), CandidateConfig(), Uncertainty())
    assert p.experiment.init_pulls == 0 and p.truth.source == "fresh"


def test_original_is_the_code():
    p = get_protocol("original")
    assert p.observation.model == "quadtree" and p.observation.block == (12.0, 38.5)
    assert p.gpis.prior == "zero" and p.gpis.truncation == 5.0 and p.gpis.gradients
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


def test_original_standardises_the_shape():
    import numpy as np

    from mabgrasp.planar.shapes import builtin_shape
    from mabgrasp.planar.standardise import principal_axis

    p = get_protocol("original")
    assert p.shape.standardise and p.candidates.center_offset == -0.5
    problem = p.build_problem(builtin_shape("ellipse"), n_grasps=5)
    m = problem.grid_size
    gx, gy = np.meshgrid(np.arange(m), np.arange(m))
    inside = problem.shape.sdf < 0
    pts = np.stack([gx[inside], gy[inside]], axis=1).astype(float)
    # Centroid at the code's M/2 - 1 (0-based), major axis vertical, farthest
    # point 7/16 M away (within a cell: grid resolution and the blur).
    np.testing.assert_allclose(pts.mean(axis=0), [m / 2 - 1] * 2, atol=0.3)
    assert abs(principal_axis(pts)[1]) > 0.99
    assert abs(np.hypot(*(pts - m / 2 + 1).T).max() - 7 * m / 16) < 1.0
    # The stated protocol leaves the shape as placed (the ellipse lies along x).
    s = get_protocol("stated").build_problem(builtin_shape("ellipse"), n_grasps=5)
    inside = s.shape.sdf < 0
    pts = np.stack([gx[inside], gy[inside]], axis=1).astype(float)
    assert abs(principal_axis(pts)[0]) > 0.99
