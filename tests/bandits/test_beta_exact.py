"""Exact checks of the Beta helpers (``mabgrasp/bandits/_beta.py``), written
against the mutants that survived the mutation driver (issue 26, item 5).

References are independent of the module: SciPy's Boost incomplete beta, the
binomial sum written out with ``math.comb``, and closed forms. Tolerances are
stated at each assertion. The helpers are called through ``py_func`` where a
branch is checked on its own, so the checks run fast under the driver too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special

from mabgrasp.bandits import _beta


def _binom_cdf(n: int, r: int, x: float) -> float:
    """``P(Bin(n, x) <= r)``, summed term by term (exact rationals for the coefficients)."""
    return sum(math.comb(n, j) * x**j * (1.0 - x) ** (n - j) for j in range(r + 1))


def test_lbeta_is_log_of_the_beta_function():
    for a, b in [(0.5, 0.5), (2.0, 3.0), (7.5, 1.25), (300.0, 40.0)]:
        assert _beta._lbeta(a, b) == pytest.approx(special.betaln(a, b), rel=1e-13, abs=1e-13)


@pytest.mark.parametrize("n", [1, 2, 5, 12, 40, 63])
def test_binomial_lower_tail_matches_the_written_out_sum(n):
    for r in range(n):
        for x in (1e-3, 0.1, 0.37, 0.5, 0.81, 0.999):
            ref = _binom_cdf(n, r, x)
            assert _beta._binom_lower(n, r, x) == pytest.approx(ref, rel=1e-12, abs=1e-300)


def test_binomial_lower_tail_edges():
    f = _beta._binom_lower
    # r >= n: the whole distribution; x <= 0: all mass at 0; x >= 1: at n > r.
    assert f(5, 5, 0.3) == 1.0 and f(5, 7, 0.3) == 1.0
    assert f(5, 2, 0.0) == 1.0 and f(5, 2, -0.5) == 1.0
    assert f(5, 2, 1.0) == 0.0 and f(5, 2, 1.5) == 0.0
    assert f(5, 0, 0.5) == 0.5**5
    # Near x = 1 the ratio x / (1 - x) is huge and the rescaling must keep the
    # value: P(Bin(63, x) <= 62) = 1 - x^63.
    x = 1.0 - 1e-9
    assert f(63, 62, x) == pytest.approx(-math.expm1(63 * math.log(x)), rel=1e-6, abs=0.0)
    x = 1.0 - 1e-13
    assert f(63, 62, x) == pytest.approx(-math.expm1(63 * math.log(x)), rel=1e-3, abs=0.0)


def test_binomial_rescaling_keeps_values_that_pass_1e200():
    """``x / (1 - x) = 1e12``: the partial terms pass 1e200 and are rescaled;
    the value needs every rescale exactly undone (a power of ten, 1e200 = e^460.517)."""
    x = 1.0 - 1e-12
    for r in (50, 55, 62):
        assert _beta._binom_lower(63, r, x) == pytest.approx(
            _exact_cdf(63, r, x), rel=1e-9, abs=0.0
        )


def _exact_cdf(n: int, r: int, x: float) -> float:
    from fractions import Fraction

    fx = Fraction(x)
    return float(sum(math.comb(n, j) * fx**j * (1 - fx) ** (n - j) for j in range(r + 1)))


@pytest.mark.xfail(strict=True, reason="s * exp(log_scale) underflows: exp(-819) is 0")
def test_binomial_tail_below_1e_300_of_the_scale_but_representable():
    """Found while writing the rescaling test: after two rescales ``log_scale``
    is -819, ``exp`` of it is 0 and the tail, 9.4e-260, comes out 0. Left
    (a probability below 1e-250 decides nothing in the index); see docs/testing.md."""
    x = 1.0 - 1e-12
    assert _beta._binom_lower(63, 40, x) == pytest.approx(_exact_cdf(63, 40, x), rel=1e-9, abs=0.0)


def test_binomial_states_are_small_integers():
    f = _beta._binomial
    assert f(1.0, 1.0) and f(3.0, 61.0) and f(32.0, 32.0)
    assert not f(32.0, 33.0), "a + b = 65 > 64"
    assert not f(2.5, 3.0) and not f(3.0, 2.5)


@pytest.mark.parametrize(
    "a,b",
    [
        (1.0, 1.0),
        (2.0, 5.0),
        (30.0, 34.0),
        (40.0, 30.0),
        (0.5, 0.7),
        (2.5, 1.5),
        (120.0, 80.0),
        (1.0, 90.0),
        (90.0, 1.0),
        (3.0, 200.0),
    ],
)
def test_upper_tail_matches_scipy_on_both_sides_of_the_mode(a, b):
    for x in np.linspace(0.0005, 0.9995, 41):
        ref = float(special.betaincc(a, b, x))
        got = _beta.upper_tail(a, b, float(x))
        assert got == pytest.approx(ref, rel=1e-10, abs=1e-280)


def test_regularised_incomplete_beta_edges_and_both_branches():
    f = _beta._reg_inc_beta
    for a, b in [(2.5, 3.5), (0.6, 9.0), (150.0, 20.0)]:
        lb = _beta._lbeta(a, b)
        assert f(a, b, 0.0, lb) == 0.0 and f(a, b, -0.1, lb) == 0.0
        assert f(a, b, 1.0, lb) == 1.0 and f(a, b, 1.1, lb) == 1.0
        # Below and above the switch point (a + 1) / (a + b + 2).
        s = (a + 1.0) / (a + b + 2.0)
        for x in (0.3 * s, 0.999 * s, s, min(1.0 - 1e-6, 1.001 * s), s + 0.5 * (1 - s)):
            assert f(a, b, x, lb) == pytest.approx(special.betainc(a, b, x), rel=1e-11, abs=1e-300)


def test_continued_fraction_against_its_closed_form():
    """``I_x(a, b) = x^a (1-x)^b / (a B(a, b)) * cf``: the fraction itself, from SciPy."""
    for a, b, x in [(2.0, 3.0, 0.2), (5.5, 1.5, 0.6), (0.7, 0.9, 0.3), (40.0, 60.0, 0.35)]:
        pre = math.exp(a * math.log(x) + b * math.log1p(-x) - special.betaln(a, b)) / a
        assert _beta._betacf(a, b, x) == pytest.approx(special.betainc(a, b, x) / pre, rel=1e-12)


def test_lentz_step_and_its_tiny_guards():
    c, d = _beta._lentz.py_func(0.5, 2.0, 0.25)
    assert (c, d) == pytest.approx((1.0 + 0.5 / 2.0, 1.0 / (1.0 + 0.5 * 0.25)), rel=1e-15)
    # d = 1 + aa d = 0 is replaced by 1e-300 (then inverted), c = 1 + aa / c too.
    c, d = _beta._lentz.py_func(-1.0, 1.0, 1.0)
    assert c == 1e-300 and d == 1.0 / 1e-300


@pytest.mark.parametrize(
    "a,b",
    [
        (1.0, 4.0),
        (4.0, 1.0),
        (2.0, 2.0),
        (7.0, 3.0),
        (0.5, 0.5),
        (2.5, 8.5),
        (300.0, 120.0),
        (30.0, 34.0),
        (1.0, 1.0),
    ],
)
def test_upper_quantile_inverts_scipy_tail(a, b):
    for g in (1e-12, 1e-6, 1e-3, 0.05, 0.5, 0.9, 0.999):
        ref = float(special.betainccinv(a, b, g))
        assert _beta.upper_quantile(a, b, g, 0.0, 1.0) == pytest.approx(ref, abs=1e-9)


def test_quantile_returns_the_tail_of_the_point_it_returns():
    for a, b, g in [
        (3.0, 5.0, 0.01),
        (20.0, 30.0, 1e-5),
        (2.5, 1.5, 0.3),
        (1.0, 6.0, 0.2),
        (6.0, 1.0, 0.2),
    ]:
        x, t = _beta._quantile(a, b, g, 0.0, 1.0, 0.5)
        assert t == pytest.approx(float(special.betaincc(a, b, x)), rel=1e-9, abs=0.0)
        assert t == pytest.approx(g, rel=1e-8, abs=0.0)


def test_quantile_closed_forms_at_a_or_b_one():
    # Beta(1, b): P(p > x) = (1 - x)^b; Beta(a, 1): 1 - x^a.
    x, t = _beta._quantile(1.0, 3.0, 0.2, 0.0, 1.0, 0.5)
    assert x == pytest.approx(1.0 - 0.2 ** (1 / 3), rel=1e-14) and t == 0.2
    x, t = _beta._quantile(4.0, 1.0, 0.2, 0.0, 1.0, 0.5)
    assert x == pytest.approx(0.8**0.25, rel=1e-14) and t == 0.2


def test_quantile_respects_the_bracket_and_a_bad_start():
    # The root of P(p > x) = g inside (lo, hi), whatever the start.
    a, b, g = 5.0, 9.0, 0.02
    ref = float(special.betainccinv(a, b, g))
    for x0 in (-3.0, 0.0, ref, 0.9999, 1.0, 7.0):
        assert _beta._quantile(a, b, g, 0.0, 1.0, x0)[0] == pytest.approx(ref, abs=1e-10)
    # A bracket just around the root.
    assert _beta._quantile(a, b, g, ref - 1e-3, ref + 1e-3, ref - 1e-3)[0] == pytest.approx(
        ref, abs=1e-10
    )
    # A start where the tail underflows to 0: bisection takes over.
    a, b, g = 3.0, 200.0, 1e-200
    assert _beta.upper_tail(a, b, 0.999) == 0.0
    got = _beta._quantile(a, b, g, 0.0, 1.0, 0.999)[0]
    assert float(special.betaincc(a, b, got)) == pytest.approx(g, rel=1e-6, abs=0.0)


def test_normal_start_is_the_normal_approximation():
    """A & S 26.2.23 gives the upper-``t`` normal quantile within 4.5e-4; the
    start is the mean plus ``z`` standard deviations of Beta(a, b)."""
    from scipy import stats

    for a, b in [(2.0, 3.0), (40.0, 25.0), (0.7, 3.0)]:
        n = a + b
        sd = math.sqrt(a * b / (n * n * (n + 1.0)))
        for g in (1e-6, 0.01, 0.3, 0.5, 0.7, 0.99):
            z = float(stats.norm.isf(g))
            got = _beta._normal_start(a, b, g)
            assert got == pytest.approx(a / n + z * sd, abs=4.6e-4 * sd)


def test_beta_interval_and_upper_quantiles_match_scipy():
    alpha = np.array([1.0, 2.0, 9.0, 0.5, 150.0, 3.0])
    beta = np.array([1.0, 7.0, 2.0, 0.5, 90.0, 1.0])
    low, high = _beta.beta_interval(alpha, beta, 0.025)
    np.testing.assert_allclose(low, special.betaincinv(alpha, beta, 0.025), atol=1e-9)
    np.testing.assert_allclose(high, special.betainccinv(alpha, beta, 0.025), atol=1e-9)
    q = _beta.upper_quantiles(alpha, beta, 0.1)
    np.testing.assert_allclose(q, special.betainccinv(alpha, beta, 0.1), atol=1e-9)
    assert q.shape == (6,) and low.shape == high.shape == (6,)
