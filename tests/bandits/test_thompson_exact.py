"""Exact and fast checks of Thompson sampling's decision law
(``mabgrasp/bandits/thompson.py`` and ``thompson_index.py``), written against
the mutants that survived the mutation driver (issue 26, item 5).

The law references are independent: argmax probabilities of independent
Beta draws by numerical integration, and Russo's top-two law written out.
The index's bookkeeping (groups, solo arms, lists) is checked against its
definition: after any sequence of updates, every arm is filed under its own
posterior state.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special, stats

from mabgrasp.bandits import thompson_index as ti
from mabgrasp.bandits import thompson_state as tst
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.bandits.thompson import ThompsonIndex, ThompsonSampling, TopTwoThompson
from mabgrasp.errors import ConfigError
from mabgrasp.rng import generator_key


def _argmax_law(alpha, beta):
    x = np.linspace(0.0, 1.0, 20_001)[1:-1]
    cdf = np.clip(special.betainc(alpha[:, None], beta[:, None], x[None, :]), 1e-300, None)
    pdf = stats.beta.pdf(x[None, :], alpha[:, None], beta[:, None])
    others = np.exp(np.log(cdf).sum(axis=0)[None, :] - np.log(cdf))
    p = np.trapezoid(pdf * others, x, axis=1)
    return p / p.sum()


def _small_mixed():
    """Two groups, solo arms with large and with non-integer states."""
    alpha = np.array([1.0, 1.0, 1.0, 2.0, 2.0, 40.0, 25.0, 2.5, 3.0, 1.5])
    beta = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 30.0, 20.0, 1.5, 2.0, 0.7])
    return alpha, beta


def test_top_two_parameters_are_checked_and_kept():
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ConfigError, match=r"(?<![A-Za-z])beta(?![A-Za-z])"):
            TopTwoThompson(bad)
    with pytest.raises(ConfigError, match=r"(?<![A-Za-z])max_tries(?![A-Za-z])"):
        TopTwoThompson(0.5, 0)
    p = TopTwoThompson(0.3, 7)
    assert (p.beta, p.leader_prob, p.max_tries) == (0.3, 0.3, 7)
    d = TopTwoThompson()
    assert (d.beta, d.leader_prob, d.max_tries) == (0.5, 0.5, 100)
    assert TopTwoThompson(0.5, 1).max_tries == 1
    t = ThompsonSampling()
    assert (t.leader_prob, t.max_tries, t.delta, t.name) == (1.0, 1, 1e-3, "thompson")
    assert TopTwoThompson.name == "ttts"


def test_fused_state_carries_the_parameters_and_the_index():
    p = TopTwoThompson(0.3, 7)
    p.reset(6, 100)
    post = BetaPosterior(6)
    st = p.fused_state(post)
    assert (st.delta, st.leader_prob, st.max_tries) == (1e-3, 0.3, 7)
    assert type(st.delta) is float and type(st.max_tries) is int
    assert st.fs is p._fs and st.ist is p._ist and st.gs is p._gs and st.ladder is p._ladder
    assert st.fs.shape == (4, 6) and st.ladder.shape == (tst._S * tst._S, tst._LADDER)
    # A posterior of another size is refused until the policy is reset for it.
    with pytest.raises(ConfigError, match="prepare"):
        p.fused_state(BetaPosterior(9))
    p.reset(9, 100)
    st = p.fused_state(BetaPosterior(9))
    assert st.fs.shape == (4, 9) and p._fs.shape == (4, 9)
    with pytest.raises(ConfigError, match="prepare"):
        ThompsonSampling().fused_state(BetaPosterior(3))


@pytest.mark.parametrize("cls,args", [(ThompsonSampling, ()), (TopTwoThompson, (0.4, 3))])
def test_select_is_the_kernel_on_the_generators_key(cls, args):
    alpha, beta = _small_mixed()
    post = BetaPosterior.from_arrays(alpha, beta)
    pol = cls(*args)
    pol.reset(alpha.size, 100)
    got = pol.select(post, np.random.default_rng(5), 40)
    key = generator_key(np.random.default_rng(5))
    ref = ti.ts_choose(
        key,
        alpha,
        beta,
        40,
        -1,
        *tst.new_state(alpha.size),
        pol.delta,
        pol.leader_prob,
        pol.max_tries,
    )
    np.testing.assert_array_equal(got, ref)
    assert got.dtype == np.int64
    assert pol.select(post, np.random.default_rng(5)).shape == (1,), "one arm by default"
    with pytest.raises(ConfigError, match="k"):
        pol.select(post, np.random.default_rng(5), 0)


def test_thompson_law_on_a_small_mixed_posterior():
    alpha, beta = _small_mixed()
    n = 30_000
    got = np.bincount(
        ti.ts_choose(np.uint64(3), alpha, beta, n, -1, *tst.new_state(10), 1e-3), minlength=10
    )
    p = _argmax_law(alpha, beta)
    big = n * p > 10
    assert stats.chisquare(got[big], got[big].sum() * p[big] / p[big].sum()).pvalue > 1e-3
    assert got[~big].sum() <= max(30, 3 * n * p[~big].sum())


def test_exclusion_gives_the_law_of_the_other_arms():
    alpha, beta = _small_mixed()
    n = 20_000
    for ex in (5, 0, 9):
        got = np.bincount(
            ti.ts_choose(np.uint64(8), alpha, beta, n, ex, *tst.new_state(10), 1e-3), minlength=10
        )
        assert got[ex] == 0
        rest = np.array([j for j in range(10) if j != ex])
        p = _argmax_law(alpha[rest], beta[rest])
        big = n * p > 10
        g = got[rest][big]
        assert stats.chisquare(g, g.sum() * p[big] / p[big].sum()).pvalue > 1e-3


def test_top_two_law_with_many_tries():
    """Russo's law: P(i) = b P_i + (1 - b) sum_{j != i} P_j P_i / (1 - P_j)."""
    a = np.array([6.0, 4.0, 3.0, 1.0])
    b = np.array([3.0, 3.0, 3.0, 1.0])
    law = _argmax_law(a, b)
    lead = 0.35
    ref = lead * law
    for j in range(4):
        mask = np.arange(4) != j
        ref[mask] += (1 - lead) * law[j] * law[mask] / (1 - law[j])
    n = 30_000
    got = np.bincount(
        ti.ts_choose(np.uint64(12), a, b, n, -1, *tst.new_state(4), 1e-3, lead, 100), minlength=4
    )
    assert stats.chisquare(got, n * ref).pvalue > 1e-3
    # Plain Thompson is a different law here.
    assert stats.chisquare(got, n * law).pvalue < 1e-6


def test_one_arm_and_draw_counts():
    a, b = np.array([3.0]), np.array([2.0])
    assert (
        ti.ts_choose(np.uint64(1), a, b, 5, -1, *tst.new_state(1), 1e-3, 0.5, 10).tolist()
        == [0] * 5
    )
    out = ti.ts_choose(np.uint64(1), *_small_mixed(), 0, -1, *tst.new_state(10), 1e-3)
    assert out.shape == (0,) and out.dtype == np.int64


def _check_index(alpha, beta, fs, ist, gs):
    """Every arm filed under its own state: groups hold exactly their arms."""
    k = alpha.size
    np.testing.assert_array_equal(fs[tst._CA], alpha)
    np.testing.assert_array_equal(fs[tst._CB], beta)
    meta = gs[tst._META]
    groups = {}
    for i in range(k):
        a, b = alpha[i], beta[i]
        grouped = a == int(a) and b == int(b) and a + b <= tst._S and a >= 1 and b >= 1
        assert ist[tst._KIND, i] == (tst._GROUP if grouped else tst._SOLO)
        if grouped:
            groups.setdefault((int(a) - 1) * tst._S + int(b) - 1, set()).add(i)
    active = set(gs[tst._ACTIVE, : meta[tst._NACT]].tolist())
    assert active == set(groups)
    for s, members in groups.items():
        assert gs[tst._GSIZE, s] == len(members)
        walk, i, prev = [], gs[tst._GHEAD, s], -1
        while i >= 0:
            assert ist[tst._GPREV, i] == prev
            walk.append(i)
            prev, i = i, ist[tst._GNEXT, i]
        assert set(walk) == members and len(walk) == len(members)
        assert gs[tst._APOS, s] >= 0 and gs[tst._ACTIVE, gs[tst._APOS, s]] == s
    solos = set(np.flatnonzero(ist[tst._KIND] == tst._SOLO).tolist())
    listed = ist[tst._SLIST, : meta[tst._NSOLO]].tolist()
    assert set(listed) == solos and len(listed) == len(solos)
    for t, i in enumerate(listed):
        assert ist[tst._SPOS, i] == t


def test_index_files_every_arm_under_its_state_through_updates():
    rng = np.random.default_rng(40)
    k = 30
    alpha, beta = np.ones(k), np.ones(k)
    state = tst.new_state(k)
    fs, ist, gs, ladder = state
    assert fs.shape == (4, k) and ist.shape == (7, k) and gs.shape == (6, tst._S * tst._S)
    assert np.isnan(fs[:2]).all() and (ist[tst._KIND] == tst._NONE).all()
    assert (gs[tst._GSIZE] == 0).all() and (gs[tst._META, :4] == 0).all()
    assert (ladder[:, 0] == 0).all() and np.isnan(ladder[:, 1:]).all()
    for step in range(300):
        arms = rng.integers(0, k, size=int(rng.integers(1, 4)))
        for arm in arms:
            if rng.random() < 0.5:
                alpha[arm] += 1
            else:
                beta[arm] += 1 if rng.random() < 0.8 else 0.5
        if step % 7 == 0:
            alpha[int(rng.integers(k))] = 70.0  # leaves the groups (a + b > 64)
        ti.ts_choose(np.uint64(step), alpha, beta, 1, -1, fs, ist, gs, ladder, 1e-3)
        _check_index(alpha, beta, fs, ist, gs)
    assert gs[tst._META, tst._DECISIONS] == 300


def test_resync_arms_matches_a_full_sync():
    rng = np.random.default_rng(41)
    k = 40
    alpha = rng.integers(1, 6, k).astype(float)
    beta = rng.integers(1, 6, k).astype(float)
    pol = ThompsonSampling()
    pol.reset(k, 100)
    post = BetaPosterior.from_arrays(alpha.copy(), beta.copy())
    ix = pol.fused_state(post)
    ti.index_start(ix, np.uint64(1), post.alpha, post.beta)
    _check_index(post.alpha, post.beta, ix.fs, ix.ist, ix.gs)
    moved = np.array([31, 4, 17, 22], np.int64)
    post.alpha[[31, 4]] += 1.0
    post.beta[17] += 2.0  # 22 listed but unchanged
    ti.resync_arms(ix, post.alpha, post.beta, moved, 0, 4)
    _check_index(post.alpha, post.beta, ix.fs, ix.ist, ix.gs)
    post.beta[9] += 1.0
    ti.index_update(ix, 9, 0.0, post.alpha, post.beta)
    _check_index(post.alpha, post.beta, ix.fs, ix.ist, ix.gs)
    # A slice of the arms only: those outside it stay as they were.
    post.alpha[[1, 2]] += 1.0
    ti.resync_arms(ix, post.alpha, post.beta, np.array([1, 2], np.int64), 0, 1)
    assert ix.fs[tst._CA, 1] == post.alpha[1] and ix.fs[tst._CA, 2] == post.alpha[2] - 1.0


def test_solo_bound_is_an_upper_bound_on_the_quantile():
    for a, b in [(40.0, 30.0), (2.5, 1.5), (70.0, 3.0), (300.0, 200.0)]:
        for delta in (1e-3, 0.2):
            q = ti._solo_bound(a, b, delta, a / (a + b))
            ref = special.betainccinv(a, b, delta)
            assert ref <= q <= ref + 1e-6
            assert special.betaincc(a, b, q) <= delta


def test_pick_member_skips_start_and_excluded():
    alpha = np.ones(6)
    beta = np.ones(6)
    fs, ist, gs, ladder = tst.new_state(6)
    tst._sync(alpha, beta, fs, ist, gs)
    s = tst._state_id(1.0, 1.0)
    assert s == 0 and tst._state_id(3.0, 2.0) == 2 * tst._S + 1
    order = []
    i = gs[tst._GHEAD, s]
    while i >= 0:
        order.append(int(i))
        i = ist[tst._GNEXT, i]
    picks = [ti._pick_member(gs, ist, s, r, order[1], order[3]) for r in range(4)]
    assert picks == [order[0], order[2], order[4], order[5]]


def test_fused_form_is_the_index_kernels():
    for cls in (ThompsonSampling, TopTwoThompson):
        ff = cls.fused_form
        assert ff.state is ThompsonIndex
        assert (ff.start, ff.decide, ff.update) == (
            ti.index_start,
            ti.index_decide,
            ti.index_update,
        )


def test_a_new_posterior_size_is_refused_until_reset():
    """A posterior of another size is an error naming prepare(), never a silent
    re-index; a reset for the new size keeps the budget it is given."""
    p = ThompsonSampling()
    p.reset(6, 123)
    with pytest.raises(ConfigError, match="prepare"):
        p.fused_state(BetaPosterior(9))
    p.reset(9, 123)
    p.fused_state(BetaPosterior(9))
    assert p.n_arms == 9 and p.budget == 123


@pytest.mark.parametrize("cls,args", [(ThompsonSampling, ()), (TopTwoThompson, (0.4, 3))])
def test_the_index_persists_across_calls_and_through_its_state(cls, args):
    """Calls share one index (it steers which draws are made): the same arms as
    the kernel on one persistent state, and as a policy resumed from state_dict."""
    alpha, beta = _small_mixed()
    post = BetaPosterior.from_arrays(alpha.copy(), beta.copy())
    pol = cls(*args)
    pol.reset(10, 1000)
    state = tst.new_state(10)
    rng, rng_ref = np.random.default_rng(9), np.random.default_rng(9)
    upd = np.random.default_rng(10)
    got, ref = [], []
    for _ in range(30):
        got.append(pol.select(post, rng, 3))
        ref.append(
            ti.ts_choose(
                generator_key(rng_ref),
                post.alpha,
                post.beta,
                3,
                -1,
                *state,
                pol.delta,
                pol.leader_prob,
                pol.max_tries,
            )
        )
        arm = int(got[-1][0])
        post.update(np.array([arm]), np.array([float(upd.random() < 0.6)]))
    np.testing.assert_array_equal(np.concatenate(got), np.concatenate(ref))
    st = pol.state_dict()
    assert set(st) == {"_fs", "_ist", "_gs"}
    other = cls(*args)
    other.reset(10, 1000)
    other.load_state_dict(st)
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(10):
        np.testing.assert_array_equal(pol.select(post, a, 4), other.select(post, b, 4))
