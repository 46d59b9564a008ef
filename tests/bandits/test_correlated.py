"""The grasp kernel, its neighbour lists, the correlated update and the
correlated policies (issue 15)."""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest

from mabgrasp.bandits import BernoulliArms, BetaPosterior
from mabgrasp.bandits._correlated import EA, EB, NF, NS
from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.correlated import CorrelatedThompson, CorrelatedTopTwo, DexNetCorrelated
from mabgrasp.bandits.registry import POLICY_NAMES, make_policy
from mabgrasp.bandits.similarity import GraspFeatures, KernelConfig, grasp_kernel, neighbour_lists
from mabgrasp.errors import ConfigError
from mabgrasp.planning.planner import Planner, build_stopping


def _features(k: int, seed: int = 0, radius: float = 8.0) -> GraspFeatures:
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.uniform(size=k))
    t = rng.uniform(0, 2 * np.pi, k)
    centers = np.stack([20 + r * np.cos(t), 20 + r * np.sin(t)], axis=1)
    return GraspFeatures(centers, rng.uniform(0, np.pi, k))


# -- the kernel --------------------------------------------------------------------


def test_kernel_is_symmetric_with_unit_diagonal_and_period_pi_in_the_angle():
    cfg = KernelConfig(center_scale=1.3, angle_scale=0.2)
    x = _features(50)
    k = grasp_kernel(cfg, x)
    np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.diag(k), 1.0)
    assert (k > 0).all() and (k <= 1).all()
    # A grasp axis and its reverse (psi + pi) are the same grasp; any
    # multiple of pi leaves every value unchanged.
    for shift in (math.pi, -math.pi, 3 * math.pi):
        y = GraspFeatures(x.centers, x.angles + shift)
        np.testing.assert_allclose(grasp_kernel(cfg, x, y), k, rtol=0, atol=1e-12)
    # Near 0 and near pi are neighbours (distance 0.02 rad, not pi - 0.02).
    a = GraspFeatures(np.zeros((1, 2)), np.array([0.01]))
    b = GraspFeatures(np.zeros((1, 2)), np.array([math.pi - 0.01]))
    assert grasp_kernel(cfg, a, b)[0, 0] > 0.99
    # Positive semi-definite (the doubled-angle embedding makes it a plain
    # squared-exponential kernel).
    assert np.linalg.eigvalsh(k).min() > -1e-10


def test_kernel_values_follow_the_documented_length_scales():
    cfg = KernelConfig(center_scale=2.0, angle_scale=0.1)
    a = GraspFeatures(np.array([[0.0, 0.0]]), np.array([0.5]))
    b = GraspFeatures(np.array([[2.0, 0.0]]), np.array([0.5]))
    assert grasp_kernel(cfg, a, b)[0, 0] == pytest.approx(math.exp(-0.5))
    c = GraspFeatures(np.array([[0.0, 0.0]]), np.array([0.5 + 0.1]))
    assert grasp_kernel(cfg, a, c)[0, 0] == pytest.approx(
        math.exp(-0.5 * math.sin(0.1) ** 2 / 0.01))


def test_line_kernel_is_one_along_an_axis_and_a_plain_kernel_across_it():
    cfg = KernelConfig(center_scale=1.3, angle_scale=0.2, position="line")
    x = _features(60, seed=5)
    k = grasp_kernel(cfg, x)
    np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.diag(k), 1.0, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(k).min() > -1e-10
    # The same axis line, its centre moved along it and its direction reversed:
    # the same grasp, k = 1, against the centre kernel's exp(-t^2 / (2 l_c^2)).
    axis = np.stack([np.cos(x.angles), np.sin(x.angles)], axis=1)
    t = np.linspace(-6.0, 6.0, 60)
    moved = GraspFeatures(x.centers + t[:, None] * axis, x.angles + math.pi)
    np.testing.assert_allclose(np.diag(grasp_kernel(cfg, x, moved)), 1.0, rtol=0, atol=1e-12)
    plain = np.diag(grasp_kernel(KernelConfig(center_scale=1.3, angle_scale=0.2), x, moved))
    np.testing.assert_allclose(plain, np.exp(-0.5 * t**2 / 1.3**2), rtol=1e-9)
    # Moved across the axis by d at the same angle: the centre kernel's value.
    normal = np.stack([-np.sin(x.angles), np.cos(x.angles)], axis=1)
    across = GraspFeatures(x.centers + 2.0 * normal, x.angles)
    np.testing.assert_allclose(np.diag(grasp_kernel(cfg, x, across)),
                               math.exp(-0.5 * 4.0 / 1.3**2), rtol=1e-9)


def test_a_subsets_line_kernel_is_the_whole_problems_given_its_origin():
    # The split scheme hands each subset its arms and the whole problem's
    # origin: its kernel values are then the whole problem's restricted to
    # its arms, not a kernel about its own mean centre.
    cfg = KernelConfig(center_scale=0.75, angle_scale=0.15, position="line")
    x = _features(300, seed=6)
    arms = np.flatnonzero(np.mod(x.angles, np.pi) < 1.2)
    whole = grasp_kernel(cfg, x)[np.ix_(arms, arms)]
    part = GraspFeatures(x.centers[arms], x.angles[arms], origin=x.centers.mean(axis=0))
    np.testing.assert_allclose(grasp_kernel(cfg, part), whole, rtol=0, atol=1e-12)
    own = GraspFeatures(x.centers[arms], x.angles[arms])
    assert np.abs(grasp_kernel(cfg, own) - whole).max() > 1e-3
    ctx = PolicyContext(x.n_arms, centers=x.centers, angles=x.angles).subset(arms, 100)
    pol = make_policy("thompson-corr", kernel=cfg)
    pol.prepare(ctx)
    dense = whole.copy()
    dense[dense < cfg.tol] = 0.0
    np.testing.assert_allclose(pol.lists.dense(), dense, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("periodic,position", [(True, "center"), (False, "center"),
                                               (True, "line")])
@pytest.mark.parametrize("scales", [(1.5, 0.15), (0.7, 0.05), (4.0, 0.6)])
def test_neighbour_lists_are_the_dense_kernel_above_tol(periodic, position, scales):
    cfg = KernelConfig(center_scale=scales[0], angle_scale=scales[1], tol=0.05,
                       periodic=periodic, position=position)
    x = _features(400, seed=2)
    dense = grasp_kernel(cfg, x)
    dense[dense < cfg.tol] = 0.0
    lists = neighbour_lists(cfg, x)
    assert lists.indices.dtype == np.int32 and lists.weights.dtype == np.float32
    np.testing.assert_allclose(lists.dense(), dense, rtol=1e-6, atol=1e-7)
    # Each row lists the arm itself, once, with weight 1.
    rows = np.repeat(np.arange(400), np.diff(lists.indptr))
    self_entries = rows == lists.indices
    assert self_entries.sum() == 400 and (lists.weights[self_entries] == 1.0).all()
    assert lists.nbytes == 8 * 401 + 8 * lists.indices.size


def test_capped_rows_keep_the_largest_weights():
    cfg = KernelConfig(center_scale=3.0, angle_scale=0.4, max_neighbors=5)
    x = _features(300, seed=4)
    capped = neighbour_lists(cfg, x)
    full = neighbour_lists(KernelConfig(center_scale=3.0, angle_scale=0.4), x)
    assert np.diff(capped.indptr).max() <= 5
    for i in range(0, 300, 37):
        w_full = np.sort(full.weights[full.indptr[i]:full.indptr[i + 1]])[::-1]
        w_cap = np.sort(capped.weights[capped.indptr[i]:capped.indptr[i + 1]])[::-1]
        np.testing.assert_array_equal(w_cap, w_full[: w_cap.size])


@pytest.mark.parametrize("kw", [
    {"center_scale": 0.0}, {"center_scale": -1.0}, {"center_scale": float("nan")},
    {"angle_scale": 0.0}, {"angle_scale": float("nan")}, {"angle_scale": float("inf")},
    {"center_scale": "wide"}, {"tol": 0.0}, {"tol": 1.0}, {"tol": 1.5}, {"tol": float("nan")},
    {"max_neighbors": 0}, {"periodic": 1}, {"position": "contact"},
    {"position": "line", "periodic": False},
])
def test_bad_kernel_parameters_are_config_errors(kw):
    with pytest.raises(ConfigError):
        KernelConfig(**kw)


def test_bad_policy_parameters_are_config_errors():
    for kw in ({"cap": 0.0}, {"cap": float("nan")}, {"recommend": "max"}, {"level": 1.0},
               {"split": "grid"}, {"kernel": {"center_scale": 1.0}}):
        with pytest.raises(ConfigError):
            CorrelatedThompson(**kw)
    for kw in ({"beta": 1.0}, {"max_tries": -1}, {"max_tries": 1.5}):
        with pytest.raises(ConfigError):
            CorrelatedTopTwo(**kw)
    assert CorrelatedTopTwo().max_tries == 1 and CorrelatedTopTwo(max_tries=0).max_tries == 0
    with pytest.raises(ConfigError):
        GraspFeatures(np.zeros((3, 2)), np.zeros(4))


# -- the update --------------------------------------------------------------------


@pytest.mark.parametrize("cap", [None, 3.0])
def test_update_equals_a_dense_computation(cap):
    k = 120
    x = _features(k, seed=5, radius=4.0)
    pol = CorrelatedThompson(features=x, cap=cap)
    pol.reset(k, 1000)
    post = BetaPosterior(k)
    rng = np.random.default_rng(7)
    arms = rng.integers(0, k, size=600)
    rewards = (rng.random(600) < 0.4).astype(np.uint8)
    for lo in range(0, 600, 50):  # batches of every size the schemes use
        a, r = arms[lo:lo + 50], rewards[lo:lo + 50]
        post.update(a, r)
        pol.observe(a, r, post)
    kmat = grasp_kernel(pol.kernel, x)
    kmat[kmat < pol.kernel.tol] = 0.0
    np.fill_diagonal(kmat, 0.0)
    succ = np.bincount(arms, weights=rewards, minlength=k)
    fail = np.bincount(arms, weights=1 - rewards, minlength=k)
    ns, nf = kmat.T @ succ, kmat.T @ fail
    np.testing.assert_allclose(pol.fs[NS], ns, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(pol.fs[NF], nf, rtol=1e-6, atol=1e-9)
    w = np.ones(k) if cap is None else np.minimum(1.0, cap / np.maximum(ns + nf, 1e-300))
    np.testing.assert_array_equal(pol.fs[EA], 1 + succ + np.floor(w * pol.fs[NS] + 0.5))
    np.testing.assert_array_equal(pol.fs[EB], 1 + fail + np.floor(w * pol.fs[NF] + 0.5))
    # Dex-Net's plain sums: the prior, own pulls and every neighbour's evidence.
    a_plain, b_plain = pol.smoothed(post, capped=False)
    np.testing.assert_allclose(a_plain, 1 + (kmat + np.eye(k)).T @ succ, rtol=1e-6)
    np.testing.assert_allclose(b_plain, 1 + (kmat + np.eye(k)).T @ fail, rtol=1e-6)


# -- the policies ------------------------------------------------------------------


def test_correlated_policies_are_registered():
    for name in ("thompson-corr", "ttts-corr", "dexnet"):
        assert name in POLICY_NAMES
        assert make_policy(name).name == name


def test_features_come_from_the_context_and_survive_a_reset():
    x = _features(80)
    pol = make_policy("thompson-corr")
    pol.prepare(PolicyContext(80, 500, centers=x.centers, angles=x.angles))
    lists = pol.lists
    assert pol.correlated and lists.mean_degree() > 1
    pol.reset(80, 500)  # the schemes reset without features: the lists stay
    assert pol.lists is lists and pol.correlated
    pol.reset(5, 10)  # another problem without features: no kernel to act on
    assert not pol.correlated and pol.lists.indices.size == 5


@pytest.mark.parametrize("make", [CorrelatedThompson, CorrelatedTopTwo, DexNetCorrelated,
                                  partial(CorrelatedTopTwo, max_tries=0),
                                  partial(CorrelatedTopTwo, max_tries=5)])
def test_fused_and_python_paths_give_the_same_run(make):
    x = _features(150, seed=1)
    means = np.random.default_rng(2).beta(2, 4, size=150)
    runs = []
    for fused in (True, False):
        pol = make(features=x)
        p = Planner(BernoulliArms(means, seed=3), pol, build_stopping(1500), seed=4,
                    check_every=1, fused=fused)
        assert p._fused == ("cached" if fused else None)
        res = p.run()
        runs.append((p.counts.copy(), pol.fs.copy(), res.best_arm))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]


def test_live_fused_path_on_a_grasp_problem(fish_problem):
    # Features from the planner's context; live rewards inside numba.
    runs = []
    for fused in (True, False):
        p = Planner(fish_problem.sampler(0), "thompson-corr", build_stopping(800), seed=6,
                    check_every=1, fused=fused)
        assert p.policy.correlated
        res = p.run()
        runs.append((p.counts.copy(), res.best_arm))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]


def test_state_dict_round_trip_resumes_the_same_run():
    x = _features(100, seed=8)
    arms = BernoulliArms(np.random.default_rng(1).beta(2, 3, size=100), seed=2)

    def planner():
        return Planner(arms, CorrelatedTopTwo(features=x), build_stopping(2000), seed=3,
                       check_every=1, fused=False)

    whole = planner()
    whole.run()
    part = planner()
    part.run(max_steps=700)
    state = part.policy.state_dict()
    assert set(state) == {"fs", "index_f", "index_i", "index_g"}
    assert all(isinstance(v, np.ndarray) for v in state.values())
    # A fresh policy on the same problem, loaded with the state, carries on.
    fresh = CorrelatedTopTwo(features=x)
    fresh.reset(100, 2000)
    fresh.load_state_dict(state)
    part.policy = fresh
    part.run()
    np.testing.assert_array_equal(part.counts, whole.counts)
    np.testing.assert_array_equal(fresh.fs, whole.policy.fs)


@pytest.mark.parametrize("position", ["center", "line"])
def test_smoothing_finds_a_planted_plateau_faster_than_its_own_counts(position):
    # A plateau of good grasps (P = 0.8) among poor ones (P = 0.3): centres
    # within 4 cells of a point, or axis lines within 2 cells of it, and axes
    # within 0.4 rad of 1 rad. Evidence shared between the plateau's arms lets
    # the correlated policy (its kernel's position matching the plateau's)
    # settle on it with fewer pulls. Statistical: 8 seeds, the mean true P of
    # the recommended arm after 400 pulls.
    x = _features(400, seed=9, radius=10.0)
    if position == "center":
        off2 = ((x.centers - [20.0, 20.0]) ** 2).sum(1) / 16
        kernel = KernelConfig()
    else:
        normal = np.stack([-np.sin(x.angles), np.cos(x.angles)], axis=1)
        off2 = (((x.centers - [20.0, 20.0]) * normal).sum(1)) ** 2 / 4
        kernel = KernelConfig(center_scale=0.75, angle_scale=0.15, position="line")
    means = np.where(off2 + np.sin(x.angles - 1.0) ** 2 / 0.16 < 1.0, 0.8, 0.3)
    assert 10 <= (means > 0.5).sum() <= 40
    got = {}
    for name in ("thompson", "thompson-corr"):
        vals = []
        for seed in range(8):
            if name == "thompson":
                pol = make_policy(name)
            else:
                pol = make_policy(name, kernel=kernel, features=x)
            p = Planner(BernoulliArms(means, seed=seed), pol, build_stopping(400), seed=seed)
            vals.append(means[p.run().best_arm])
        got[name] = float(np.mean(vals))
    assert got["thompson-corr"] >= 0.75 and got["thompson-corr"] > got["thompson"] + 0.1


def test_lcb_recommendation_is_the_highest_lower_bound():
    from mabgrasp.bandits._beta import beta_interval

    x = _features(60, seed=3)
    pol = CorrelatedThompson(features=x, recommend="lcb", level=0.9)
    pol.reset(60, 100)
    post = BetaPosterior(60)
    rng = np.random.default_rng(4)
    arms = rng.integers(0, 60, size=400)
    r = (rng.random(400) < np.linspace(0.2, 0.8, 60)[arms]).astype(np.uint8)
    post.update(arms, r)
    pol.observe(arms, r, post)
    a, b = pol.smoothed(post)
    lo, _ = beta_interval(a, b, 0.05)
    assert pol.recommend(post, np.random.default_rng(0)) == int(np.argmax(lo))


def test_split_subsets_keep_neighbours_together():
    x = _features(600, seed=6)
    pol = CorrelatedThompson(features=x)
    pol.reset(600, 100)
    lists = pol.lists
    rows = np.repeat(np.arange(600), np.diff(lists.indptr))
    other = rows != lists.indices

    def kept(parts):
        """Share of the kernel weight between distinct arms inside one subset."""
        label = np.empty(600, np.int64)
        for s, p in enumerate(parts):
            label[p] = s
        same = (label[rows] == label[lists.indices]) & other
        return float(lists.weights[same].sum() / lists.weights[other].sum())

    parts = pol.split_arms(2, np.random.default_rng(0))
    assert sorted(np.concatenate(parts).tolist()) == list(range(600))
    assert abs(parts[0].size - parts[1].size) <= 1
    rand = np.array_split(np.random.default_rng(0).permutation(600), 2)
    assert kept(parts) > 0.8 and kept(rand) < 0.6


def test_own_interval_of_the_returned_arm_covers_its_true_mean():
    # Coverage, statistical: 30 runs (seeds 0..29) on a smooth landscape (a
    # peak of 0.8 over a floor of 0.3, wider than the kernel). The planner's
    # interval is the returned arm's own pulls' 95% interval; a calibrated
    # 95% interval covers fewer than 27 of 30 with probability 0.06, so the
    # tolerance is 27 of 30.
    x = _features(200, seed=0)
    d2 = ((x.centers - [22.0, 20.0]) ** 2).sum(1) / 9 + np.sin(x.angles - 1.0) ** 2 / 0.09
    means = 0.3 + 0.5 * np.exp(-0.5 * d2)
    own = 0
    for seed in range(30):
        pol = CorrelatedThompson(features=x)
        p = Planner(BernoulliArms(means, seed=seed), pol, build_stopping(1500), seed=seed)
        res = p.run()
        b = res.best_arm
        own += res.ci_low <= means[b] <= res.ci_high
    assert own >= 27
