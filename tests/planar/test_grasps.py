"""Candidate generators: the paper's (inside the shape) and the code's (Gaussian, diagonal)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mabgrasp.config.presets import build_problem, get_protocol
from mabgrasp.errors import ConfigError
from mabgrasp.planar.grasps import CandidateConfig, gaussian_candidates, make_candidates
from mabgrasp.planar.shapes import builtin_shape

M = 40
K = 20_000


def test_code_centres_lie_on_the_diagonal_with_the_right_law():
    c = gaussian_candidates(M, K, CandidateConfig(generator="gaussian"), np.random.default_rng(7))
    assert np.array_equal(c.centers[:, 0], c.centers[:, 1])
    x = c.centers[:, 0]
    # Mean (M - 1) / 2 within 4 standard errors; sd 5 within 4 of its standard errors.
    assert abs(x.mean() - (M - 1) / 2) < 4 * 5 / math.sqrt(K)
    assert abs(x.std() - 5.0) < 4 * 5 / math.sqrt(2 * K)
    assert c.start_radius == M / 2
    # Jaws start M / 2 from the centre on both sides.
    j1, j2 = c.jaws()
    np.testing.assert_allclose(np.hypot(*(j1 - c.centers).T), M / 2)
    np.testing.assert_allclose(np.hypot(*(j2 - c.centers).T), M / 2)
    # Angles uniform on [0, 2 pi): mean pi within 4 standard errors.
    assert c.angles.min() >= 0 and c.angles.max() < 2 * math.pi
    assert abs(c.angles.mean() - math.pi) < 4 * (2 * math.pi / math.sqrt(12 * K))


def test_independent_coordinates_option():
    cfg = CandidateConfig(generator="gaussian", diagonal=False, center_offset=1.5, center_sd=2.0)
    c = gaussian_candidates(M, K, cfg, np.random.default_rng(8))
    x, y = c.centers.T
    assert abs(np.corrcoef(x, y)[0, 1]) < 4 / math.sqrt(K)
    for v in (x, y):
        assert abs(v.mean() - ((M - 1) / 2 + 1.5)) < 4 * 2 / math.sqrt(K)
        assert abs(v.std() - 2.0) < 4 * 2 / math.sqrt(2 * K)


def test_shared_candidates_ignore_the_problem_stream():
    cfg = CandidateConfig(generator="gaussian", shared=True)
    mean = np.ones((M, M))
    a = make_candidates(mean, 50, cfg, np.random.default_rng(1))
    b = make_candidates(-mean, 50, cfg, np.random.default_rng(2))
    np.testing.assert_array_equal(a.centers, b.centers)
    np.testing.assert_array_equal(a.angles, b.angles)
    c = make_candidates(mean, 50, CandidateConfig(generator="gaussian", shared=True, seed=501),
                        np.random.default_rng(1))
    assert not np.array_equal(a.centers, c.centers)


def test_original_protocol_shares_one_candidate_set_across_shapes():
    a = build_problem(builtin_shape("fish"), "original", n_grasps=30, seed=0)
    b = build_problem(builtin_shape("star"), "original", n_grasps=30, seed=4)
    np.testing.assert_array_equal(a.candidates.centers, b.candidates.centers)
    np.testing.assert_array_equal(a.candidates.angles, b.candidates.angles)
    s1 = build_problem(builtin_shape("fish"), "stated", n_grasps=30, seed=0)
    s2 = build_problem(builtin_shape("star"), "stated", n_grasps=30, seed=4)
    assert not np.array_equal(s1.candidates.centers, s2.candidates.centers)
    assert get_protocol("original").candidates.generator == "gaussian"


def test_inside_generator_is_the_default_and_keeps_its_radius():
    c = make_candidates(builtin_shape("fish").sdf, 20, CandidateConfig(), np.random.default_rng(0))
    assert c.start_radius == pytest.approx(math.sqrt(2) * M)
    assert (c.angles < math.pi).all()


@pytest.mark.parametrize("kwargs", [{"generator": "uniform"}, {"center_sd": -1.0},
                                    {"diagonal": 1}, {"seed": -3}, {"radius_factor": math.inf}])
def test_bad_candidate_config(kwargs):
    with pytest.raises(ConfigError):
        CandidateConfig(**kwargs)
