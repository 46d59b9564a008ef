"""Beta tails and quantiles in numba (no scipy on the planning path).

The upper tail ``P(p > x)``, ``p ~ Beta(a, b)``, is the regularised incomplete
beta function, summed as a binomial tail for small integer states (``P(p > x)
= P(Bin(a + b - 1, x) <= a - 1)``) and by the continued fraction of Numerical
Recipes (Press et al., 3rd ed., Sec. 6.4) otherwise; quantiles invert it by a
safeguarded Newton iteration. Accuracy: about 1e-11 relative on the tails and
1e-9 absolute on quantiles against scipy's Boost implementation (tested).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Integer states with ``a + b`` up to this use the exact binomial sum.
_BINOMIAL = 64


@numba.njit(cache=True)
def _lbeta(a, b):
    return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)


@numba.njit(cache=True)
def _lentz(aa, c, d):
    """One modified-Lentz step with coefficient ``aa``: the new ``(c, d)``
    (``d`` already inverted); their product multiplies the fraction."""
    tiny = 1e-300
    d = 1.0 + aa * d
    if abs(d) < tiny:
        d = tiny
    c = 1.0 + aa / c
    if abs(c) < tiny:
        c = tiny
    return c, 1.0 / d


@numba.njit(cache=True)
def _betacf(a, b, x):
    """Continued fraction of the incomplete beta (modified Lentz)."""
    qab = a + b
    qap = a + 1.0
    qam = a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    if abs(d) < 1e-300:
        d = 1e-300
    d = 1.0 / d
    h = d
    for m in range(1, 100_000):
        m2 = 2 * m
        # The even and the odd coefficient of the fraction.
        c, d = _lentz(m * (b - m) * x / ((qam + m2) * (a + m2)), c, d)
        h *= d * c
        c, d = _lentz(-(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)), c, d)
        de = d * c
        h *= de
        if abs(de - 1.0) < 1e-15:
            break
    return h


@numba.njit(cache=True)
def _reg_inc_beta(a, b, x, lb):
    """``I_x(a, b)`` for real ``a, b > 0`` (``lb = log B(a, b)``), accurate in
    the lower tail."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = a * math.log(x) + b * math.log1p(-x) - lb
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


@numba.njit(cache=True)
def _binom_lower(n, r, x):
    """``P(Bin(n, x) <= r)`` for small integers.

    A sum of positive terms (no cancellation however small the result), kept
    in range by rescaling: ``x / (1 - x)`` can be huge near ``x = 1``.
    """
    if r >= n or x <= 0.0:
        return 1.0
    if x >= 1.0:
        return 0.0
    log_scale = n * math.log1p(-x)
    ratio = x / (1.0 - x)
    t = 1.0
    s = 1.0
    for j in range(r):
        t *= (n - j) / (j + 1.0) * ratio
        s += t
        if t > 1e200:
            t *= 1e-200
            s *= 1e-200
            log_scale += 460.51701859880916
    return s * math.exp(log_scale)


@numba.njit(cache=True)
def _binomial(a, b):
    return a == math.floor(a) and b == math.floor(b) and a + b <= _BINOMIAL


@numba.njit(cache=True)
def _tail(a, b, x, lb):
    if _binomial(a, b):
        # p > x  <=>  fewer than a of a + b - 1 uniforms fall below x.
        return _binom_lower(int(a + b - 1.0), int(a) - 1, x)
    return _reg_inc_beta(b, a, 1.0 - x, lb)


@numba.njit(cache=True)
def upper_tail(a, b, x):
    """``P(p > x)`` for ``p ~ Beta(a, b)``."""
    # The binomial sum needs no log B(a, b); skip its three lgammas.
    return _tail(a, b, x, 0.0 if _binomial(a, b) else _lbeta(a, b))


@numba.njit(cache=True)
def _quantile(a, b, g, lo, hi, x0):
    """``(x, P(p > x))`` with ``x`` in ``(lo, hi)`` the root of ``P(p > x) = g``.

    Safeguarded Newton on ``log P(p > x)`` from ``x0`` (a bisection step
    whenever Newton leaves the bracket); the bracket must contain the root.
    """
    if a == 1.0:
        # Closed forms: P(p > x) = (1 - x)^b for Beta(1, b), 1 - x^a for Beta(a, 1).
        x = -math.expm1(math.log(g) / b)
        return x, g
    if b == 1.0:
        x = math.exp(math.log1p(-g) / a)
        return x, g
    lb = _lbeta(a, b)
    lg = math.log(g)
    x = x0
    if not lo < x < hi:
        x = 0.5 * (lo + hi)
    t = 1.0
    converged = False
    for _ in range(200):
        t = _tail(a, b, x, lb)
        if t <= 0.0:
            hi = x
            x = 0.5 * (lo + hi)
            continue
        h = math.log(t) - lg
        if h > 0.0:
            lo = x
        else:
            hi = x
        # log-tails carry ~1e-12 relative error for large states (lgamma).
        if abs(h) < 1e-11 or hi - lo < 1e-15:
            converged = True
            break
        dh = -math.exp((a - 1.0) * math.log(x) + (b - 1.0) * math.log1p(-x) - lb) / t
        nx = x - h / dh if dh < 0.0 else 0.5 * (lo + hi)
        if not lo < nx < hi:
            nx = 0.5 * (lo + hi)
        if abs(nx - x) < 1e-15:
            converged = True
            break
        x = nx
    if not converged:
        # The last t belongs to an earlier x; callers certify bounds with it.
        t = _tail(a, b, x, lb)
    return x, t


@numba.njit(cache=True)
def _normal_start(a, b, g):
    """Normal approximation of the upper-``g`` quantile (Abramowitz & Stegun
    26.2.23 for the normal quantile, |error| < 4.5e-4): a close Newton start."""
    t = g if g < 0.5 else 1.0 - g
    w = math.sqrt(-2.0 * math.log(t))
    z = w - (2.515517 + 0.802853 * w + 0.010328 * w * w) / (
        1.0 + 1.432788 * w + 0.189269 * w * w + 0.001308 * w * w * w
    )
    if g > 0.5:
        z = -z
    n = a + b
    return a / n + z * math.sqrt(a * b / (n * n * (n + 1.0)))


@numba.njit(cache=True)
def upper_quantile(a, b, g, lo, hi):
    """``x`` in ``(lo, hi)`` with ``P(p > x) = g`` for ``p ~ Beta(a, b)``."""
    return _quantile(a, b, g, lo, hi, _normal_start(a, b, g))[0]


@numba.njit(cache=True)
def beta_interval(alpha, beta, tail):
    """Equal-tailed interval of each Beta(alpha_i, beta_i).

    Parameters
    ----------
    alpha, beta : (n,) float64
    tail : float
        Mass outside each end, ``(1 - level) / 2``.

    Returns
    -------
    low, high : (n,) float64
    """
    n = alpha.shape[0]
    low = np.empty(n)
    high = np.empty(n)
    for i in range(n):
        a = alpha[i]
        b = beta[i]
        high[i] = upper_quantile(a, b, tail, 0.0, 1.0)
        # P(p < x) = tail  <=>  P(1 - p > 1 - x) = tail, and 1 - p ~ Beta(b, a).
        low[i] = 1.0 - upper_quantile(b, a, tail, 0.0, 1.0)
    return low, high


@numba.njit(cache=True)
def upper_quantiles(alpha, beta, tail):
    """``x_i`` with ``P(p_i > x_i) = tail`` for each Beta(alpha_i, beta_i): (n,) float64."""
    out = np.empty(alpha.shape[0])
    for i in range(alpha.shape[0]):
        out[i] = upper_quantile(alpha[i], beta[i], tail, 0.0, 1.0)
    return out
