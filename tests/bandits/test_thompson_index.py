"""The grouped Thompson index: exact law, tails, and the planner's fused path."""

import numpy as np
import pytest
from scipy import special, stats

from mabgrasp.bandits import BernoulliArms, make_policy
from mabgrasp.bandits._beta import upper_quantile, upper_tail
from mabgrasp.bandits.thompson_index import _rung, _skip_rung, ts_choose
from mabgrasp.bandits.thompson_state import _LADDER, _S, new_state
from mabgrasp.models.outcomes import OutcomeTable
from mabgrasp.planning.planner import Planner, build_stopping


def _assert_fused_run_is_the_python_run(make, mode):
    """``make(fused)`` builds a planner; with ``fused`` it must take path ``mode``
    and give, pull for pull, the Python loop's run."""
    runs = {}
    for fused in (True, False):
        p = make(fused)
        assert p._fused == (mode if fused else None)
        res = p.run()
        runs[fused] = (p.counts.copy(), p.posterior.alpha.copy(), res.best_arm)
    np.testing.assert_array_equal(runs[True][0], runs[False][0])
    np.testing.assert_array_equal(runs[True][1], runs[False][1])
    assert runs[True][2] == runs[False][2]


def _mixed_posterior():
    """Groups at small states, single arms with large states, non-integer states."""
    rng = np.random.default_rng(3)
    k = 60
    alpha, beta = np.ones(k), np.ones(k)
    alpha[:20], beta[:20] = 1, 2
    alpha[20:30], beta[20:30] = 3, 2
    alpha[30:40] = rng.integers(30, 80, 10)
    beta[30:40] = rng.integers(20, 60, 10)
    alpha[40:45], beta[40:45] = 2.5, 1.7
    return alpha, beta


@pytest.mark.parametrize("delta", [1e-3, 0.2])
def test_argmax_has_the_thompson_law(delta):
    alpha, beta = _mixed_posterior()
    k = alpha.size
    n = 100_000
    got = np.bincount(ts_choose(np.uint64(7), alpha, beta, n, -1, *new_state(k), delta),
                      minlength=k)
    # Exact argmax probabilities by numerical integration:
    # P(argmax = i) = int f_i(x) prod_{j != i} F_j(x) dx.
    x = np.linspace(0.0, 1.0, 20_001)[1:-1]
    cdf = special.betainc(alpha[:, None], beta[:, None], x[None, :])
    log_all = np.log(np.clip(cdf, 1e-300, None)).sum(axis=0)
    pdf = stats.beta.pdf(x[None, :], alpha[:, None], beta[:, None])
    others = np.exp(log_all[None, :] - np.log(np.clip(cdf, 1e-300, None)))
    p = np.trapezoid(pdf * others, x, axis=1)
    p /= p.sum()
    expected = n * p
    big = expected > 20
    chi2 = float(((got[big] - expected[big]) ** 2 / expected[big]).sum())
    # Fixed seed; a p-value above 1e-3 means the frequencies match the law.
    assert stats.chi2.sf(chi2, big.sum() - 1) > 1e-3
    assert got[~big].sum() <= max(60, 3 * expected[~big].sum())


def test_excluded_arm_is_never_chosen():
    alpha, beta = _mixed_posterior()
    alpha[35], beta[35] = 500.0, 1.0  # the arm that would always win
    arms = ts_choose(np.uint64(9), alpha, beta, 2000, 35, *new_state(alpha.size), 1e-3)
    assert not np.any(arms == 35)


def test_top_two_challenger_differs_from_leader():
    # Arm 0 leads almost surely; half the decisions must go to challengers.
    a = np.array([90.0, 2.0, 2.0])
    b = np.array([10.0, 2.0, 2.0])
    arms = ts_choose(np.uint64(4), a, b, 4000, -1, *new_state(3), 1e-3, 0.5, 100)
    share = np.mean(arms != 0)
    assert 0.45 < share < 0.55


def _argmax_law(alpha, beta):
    """P(argmax = i) of independent Beta draws, by numerical integration."""
    x = np.linspace(0.0, 1.0, 20_001)[1:-1]
    cdf = np.clip(special.betainc(alpha[:, None], beta[:, None], x[None, :]), 1e-300, None)
    pdf = stats.beta.pdf(x[None, :], alpha[:, None], beta[:, None])
    others = np.exp(np.log(cdf).sum(axis=0)[None, :] - np.log(cdf))
    p = np.trapezoid(pdf * others, x, axis=1)
    return p / p.sum()


@pytest.mark.parametrize("max_tries", [0, 1, 3])
def test_top_two_decisions_have_the_capped_law(max_tries):
    # Leader I with P(beta); else up to max_tries re-draws, the first argmax
    # != I (Russo's challenger, P(j) = a_j / (1 - a_I)), and after that many
    # failures the argmax over the arms != I of one more draw:
    # P(j | I) = a_j (1 - a_I^m) / (1 - a_I) + a_I^m f_I(j).
    # Arm 1 is close to the leader 0 but concentrated, arm 2 far but wide:
    # Russo's challenger favours 2 (likelier to beat 0), the fallback 1.
    a = np.array([80.0, 20.0, 2.0])
    b = np.array([20.0, 8.0, 1.0])
    law = _argmax_law(a, b)
    lead_p, n = 0.5, 100_000
    expected = lead_p * law
    exact = lead_p * law
    for i in range(3):
        rest = np.array([j for j in range(3) if j != i])
        fallback = np.zeros(3)
        fallback[rest] = _argmax_law(a[rest], b[rest])
        redraw = np.zeros(3)
        redraw[rest] = law[rest] / (1.0 - law[i])
        fail = law[i] ** max_tries
        expected += (1.0 - lead_p) * law[i] * ((1.0 - fail) * redraw + fail * fallback)
        exact += (1.0 - lead_p) * law[i] * redraw
    got = np.bincount(ts_choose(np.uint64(11), a, b, n, -1, *new_state(3), 1e-3, lead_p,
                                max_tries), minlength=3)
    assert stats.chisquare(got, n * expected).pvalue > 1e-3
    # The fallback is not Russo's challenger: this problem tells them apart.
    assert stats.chisquare(got, n * exact).pvalue < 1e-6


def test_skip_rung_is_the_lowest_rung_whose_bound_u_clears():
    rng = np.random.default_rng(5)
    cases = [(1, 1.0), (1, 0.5), (3, 3 / 32), (7, 2.0 ** -60), (64, 0.999999)]
    cases += [(int(m), float(u)) for m, u in zip(rng.integers(1, 1000, 500),
                                                 rng.random(500) ** 4, strict=True)]
    cases += [(5000, 2.0 ** -54), (1, 2.0 ** -54)]  # none below 63; 2^-54 needs 54
    for m, u in cases:
        j = _skip_rung(m, u)
        assert 0 <= j <= 63
        assert m * 2.0 ** -j <= u or j == 63
        assert j == 0 or m * 2.0 ** -(j - 1) > u
    assert _skip_rung(5000, 2.0 ** -54) == 63 and _skip_rung(1, 2.0 ** -54) == 54


def test_ladder_rungs_are_non_decreasing():
    # The group skip looks at one rung, the lowest j with m 2^-j <= u: the
    # skip the former search for the highest rung at or below the running
    # maximum made where the rungs are non-decreasing in j. Every group
    # state, all 48 rungs.
    ladder = np.full((_S * _S, _LADDER), np.nan)
    ladder[:, 0] = 0.0
    states = [(a, b) for a in range(1, _S) for b in range(1, _S + 1 - a)]
    for a, b in states:
        s = (a - 1) * _S + (b - 1)
        for j in range(1, _LADDER):
            _rung(ladder, s, float(a), float(b), j)
    ids = [(a - 1) * _S + (b - 1) for a, b in states]
    rows = ladder[ids]
    assert np.isfinite(rows).all()
    # Non-decreasing but for rungs 46 and 47 of states (49, 2), (50, 2) and
    # (54, 2), within 3e-9 of 1, which the quantiles' accuracy there puts up
    # to 1e-10 the wrong way round.
    drops = -np.diff(rows, axis=1)
    assert (drops <= 1e-10).all()
    assert (drops > 0.0).sum() <= 3


def test_tails_and_quantiles_match_scipy():
    rng = np.random.default_rng(0)
    for _ in range(2000):
        if rng.random() < 0.5:
            a, b = (float(v) for v in rng.integers(1, 40, 2))
        else:
            a, b = (float(v) for v in rng.uniform(0.3, 3000, 2))
        x = float(rng.uniform(0.001, 0.999))
        ref = special.betaincc(a, b, x)
        if ref > 1e-250:
            assert abs(upper_tail(a, b, x) - ref) <= 1e-9 * ref + 1e-300
        g = float(10 ** rng.uniform(-12, -0.1))
        assert abs(upper_quantile(a, b, g, 0.0, 1.0) - special.betainccinv(a, b, g)) < 1e-9


def test_fused_path_replays_the_table_exactly():
    # Tiny cache rows force many refills; the posterior must still equal the
    # table's first counts[k] outcomes of every arm, wrapping past its width.
    rng = np.random.default_rng(1)
    table = OutcomeTable(rng.random((30, 50)) < rng.random(30)[:, None])
    planner = Planner(table, "thompson", build_stopping(3000), seed=2)
    planner.cache_width = 3
    res = planner.run()
    counts = planner.counts
    assert counts.sum() == res.pulls == 3000
    succ = np.array([table.outcomes[k, np.arange(c) % 50].sum() for k, c in enumerate(counts)])
    np.testing.assert_array_equal(planner.posterior.alpha - 1.0, succ)
    np.testing.assert_array_equal(planner.posterior.beta - 1.0, counts - succ)


@pytest.mark.parametrize("policy", ["thompson", "ttts"])
def test_fused_and_python_paths_give_the_same_run(policy):
    # With one pull per block both paths draw one stream key per decision from
    # the same generator, so the runs must be identical pull for pull.
    means = np.linspace(0.2, 0.7, 40)

    class PullOnly:
        def __init__(self, arms):
            self.arms = arms
            self.n_arms = arms.n_arms

        def pull(self, arms, pulls):
            return self.arms.pull(arms, pulls)

    def make(fused):
        arms = BernoulliArms(means, seed=3)
        src = arms if fused else PullOnly(arms)
        return Planner(src, make_policy(policy), build_stopping(2000), seed=4, check_every=1)

    _assert_fused_run_is_the_python_run(make, "cached")


def test_live_fused_path_gives_the_python_loops_run(fish_problem):
    # The live sampler's fused loop evaluates exactly the decided pulls in
    # numba; pull for pull it must match the Python loop, and stretches of 50
    # decisions must give the same law of counts (same sampler, same seed).
    _assert_fused_run_is_the_python_run(
        lambda fused: Planner(fish_problem.sampler(0), "thompson", build_stopping(1500), seed=6,
                              check_every=1, fused=fused), "live")
    # Long stretches: every arm's successes are exactly the sampler's rewards
    # of its first counts[k] pulls.
    sampler = fish_problem.sampler(0)
    p = Planner(sampler, "thompson", build_stopping(1500), seed=6, check_every=50)
    p.run()
    assert p.counts.sum() == 1500
    arms = np.repeat(np.arange(p.counts.size), p.counts)
    pulls = np.concatenate([np.arange(c) for c in p.counts])
    wins = np.bincount(arms, weights=fish_problem.sampler(0).pull(arms, pulls),
                       minlength=p.counts.size)
    np.testing.assert_array_equal(p.posterior.alpha - 1.0, wins)
