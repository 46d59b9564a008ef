import math
import pickle
import warnings

import numpy as np
import pytest

from mabgrasp.errors import ConfigError
from mabgrasp.planar.grasps import sample_candidates
from mabgrasp.planar.problem import build_problem
from mabgrasp.planar.shapes import builtin_shape, dataset_files, load_shape
from mabgrasp.planar.uncertainty import Uncertainty


def test_reward_is_a_function_of_seed_arm_and_pull(fish_problem):
    s = fish_problem.sampler(7)
    rng = np.random.default_rng(0)
    arms = rng.integers(0, 200, 3000)
    pulls = rng.integers(0, 300, 3000)
    whole = s.pull(arms, pulls)
    order = rng.permutation(3000)
    fresh = fish_problem.sampler(7)
    parts = np.concatenate([fresh.pull(arms[order][i : i + 7], pulls[order][i : i + 7])
                            for i in range(0, 3000, 7)])
    assert np.array_equal(whole[order], parts)
    # Pickling (as Ray does) keeps the stream.
    clone = pickle.loads(pickle.dumps(s))
    assert np.array_equal(clone.pull(arms, pulls), whole)
    assert not np.array_equal(fish_problem.sampler(8).pull(arms, pulls), whole)
    assert set(np.unique(whole)) == {0, 1}


def test_crn_and_independent_estimates_agree(fish_problem):
    # 30 arms spanning the P_F range; N samples each under both modes.
    bf = fish_problem.sampler(0).brute_force(200)
    arms = np.argsort(bf.p_f)[np.linspace(0, 199, 30).astype(int)]
    n = 1500
    crn = fish_problem.sampler(1).brute_force(n, arms=arms).p_f
    ind = fish_problem.sampler(2, crn=False).brute_force(n, arms=arms).p_f
    se = np.sqrt((crn * (1 - crn) + ind * (1 - ind)) / n) + 1e-3
    z = (crn - ind) / se
    # Independent estimates: |z| < 4 for each arm, and z is centred.
    assert np.abs(z).max() < 4.0
    assert abs(z.mean()) < 4.0 / math.sqrt(len(z))
    assert crn.max() > 0.3


def test_crn_rewards_iid_within_an_arm(fish_problem):
    s = fish_problem.sampler(3)
    bf = s.brute_force(200)
    arm = int(np.argmin(np.abs(bf.p_f - 0.5)))
    r = s.pull(np.full(4000, arm), np.arange(4000)).astype(float)
    # Lag-1 autocorrelation of an i.i.d. Bernoulli sequence: ~N(0, 1/n).
    ac = np.corrcoef(r[:-1], r[1:])[0, 1]
    assert abs(ac) < 4 / math.sqrt(4000)


def test_outcome_table_and_worst_case(fish_problem):
    t = fish_problem.sampler(0).outcome_table(100)
    assert t.outcomes.shape == (200, 100)
    again = fish_problem.sampler(0).pull(np.arange(200).repeat(100), np.tile(np.arange(100), 200))
    assert np.array_equal(t.outcomes.ravel(), again.astype(bool))
    w = t.misleading(top=100)
    assert np.array_equal(w.p_f(), t.p_f())
    order = np.argsort(-t.p_f(), kind="stable")
    top, bottom = order[:100], order[100:]
    assert (np.diff(w.outcomes[top].astype(int), axis=1) >= 0).all()  # failures first
    assert (np.diff(w.outcomes[bottom].astype(int), axis=1) <= 0).all()  # successes first
    assert np.array_equal(w.pull([top[0]] * 3, [0, 100, 201]), w.outcomes[top[0], [0, 0, 1]])


def test_zero_uncertainty_top_grasps_are_certain():
    p = build_problem(builtin_shape("box"), n_grasps=200, seed=0,
                      uncertainty=Uncertainty(0, 0, 0, 0.5, 0, 0))
    bf = p.sampler(0).brute_force(50)
    assert bf.p_f.max() == 1.0


def test_kimia_shapes_mostly_have_a_grasp_above_half(kimia_dir):
    best = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in dataset_files(kimia_dir):
            p = build_problem(load_shape(f), n_grasps=300, seed=0)
            s = p.sampler(0)
            screen = s.brute_force(30).p_f
            top = np.argsort(-screen)[:6]
            # Re-estimate the screened arms on fresh pulls (30..229, disjoint from the
            # screen's 0..29, so independent of it): the screen's max is biased up.
            best.append(s.brute_force(200, arms=top, start=30).p_f.max())
    best = np.array(best)
    assert len(best) == 99
    assert (best > 0.5).mean() > 0.5, f"only {(best > 0.5).sum()} of 99 shapes"


def test_bad_inputs(fish_problem):
    with pytest.raises(ConfigError, match="n_grasps"):
        build_problem(builtin_shape("disc"), n_grasps=0)
    with pytest.raises(ConfigError, match="n_grasps"):
        sample_candidates(np.zeros((40, 40)), 0, np.random.default_rng(0))
    for field in ("sigma_psi", "sigma_y", "sigma_mu", "sigma_phi", "sigma_t"):
        for bad in (-1.0, float("nan"), float("inf")):
            with pytest.raises(ConfigError, match=field):
                Uncertainty(**{field: bad})
    s = fish_problem.sampler(0)
    with pytest.raises(ConfigError):
        s.pull([200], [0])
    with pytest.raises(ConfigError):
        s.pull([0], [-1])
    with pytest.raises(ConfigError, match="jaw_width"):
        build_problem(builtin_shape("disc"), jaw_width=-2)


def test_jaw_width_limit_fails_wide_grasps():
    shape = builtin_shape("box")
    wide = build_problem(shape, n_grasps=100, seed=0).sampler(0).brute_force(50).p_f
    narrow = build_problem(shape, n_grasps=100, seed=0, jaw_width=5.0).sampler(0)
    assert wide.max() > 0.3
    # Only grasps across a corner fit in 5 cells, and those need mu > 1.
    assert narrow.brute_force(50).p_f.max() < 0.1


def test_pulls_beyond_the_shape_cache_give_the_same_rewards(fish_problem):
    # A sampler with a tiny cache serves indices past it from recent blocks;
    # rewards must equal those of a sampler that caches everything.
    small = fish_problem.sampler(0, max_cached_shapes=64)
    big = fish_problem.sampler(0)
    js = np.arange(40, 300)
    one_by_one = np.array([small.pull([3], [j])[0] for j in js])
    np.testing.assert_array_equal(one_by_one, big.pull(np.full(js.size, 3), js))
    assert len(small._far) <= small.far_blocks
