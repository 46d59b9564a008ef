"""Fast Beta draws for Thompson-style policies (numba, counter-based stream).

numpy's ``Generator.beta`` takes about 100 ns a draw here; these kernels use
exact special cases instead: Beta(1, 1)
is uniform; for integers with ``a + b - 1 <= 12``, the ``a``-th smallest of
``a + b - 1`` uniforms (order statistics); Beta(1, b) is ``1 - U^(1/b)`` and
Beta(a, 1) is ``U^(1/a)``; otherwise ``G_a / (G_a + G_b)`` with
``G_n = -log(U_1 ... U_n)`` for integer ``n <= 16`` (a sum of exponentials)
and Marsaglia & Tsang's method ("A simple method for generating gamma
variables", 2000) for the rest.

Uniforms come from one counter-based SplitMix64 stream per call, ``u_n =
mix64(seed + n * golden)``, keyed by an integer drawn from the caller's
``numpy.random.Generator``: the counter is the only dependency between
draws, so the hashing pipelines.
"""

#: numba cache salt: ecbe316763061735 (tools/numba_salt.py)
from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.rng import STREAM_POLICY, mix64

_SMALL = 16
#: Largest ``a + b - 1`` for which Beta(a, b) is drawn as an order statistic.
_ORDER = 12
_G = np.uint64(0x9E3779B97F4A7C15)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


@numba.njit(inline="always", cache=True)
def _u(seed, n):
    """The n-th uniform of the stream ``seed``, in (0, 1]: the top value rounds to
    1.0 (probability 2^-53), which callers that index with it must clamp."""
    h = mix64(seed + np.uint64(n) * _G)
    # Through int64: a signed conversion is one instruction, unsigned is not.
    return float(np.int64(h >> _S11)) * _INV53 + 0.5 * _INV53


@numba.njit(cache=True)
def _gamma(seed, n, a):
    """Gamma(a, 1) from uniforms ``n, n + 1, ...``; returns (value, next n).

    Called, not IR-inlined: a Beta draw takes two, and inlining both copies of
    the rejection loop into every draw's body cost ~1 s of the first compile."""
    if a == math.floor(a) and a <= _SMALL:
        prod = 1.0
        for _ in range(int(a)):
            prod *= _u(seed, n)
            n += 1
        return -math.log(prod), n
    boost = 1.0
    if a < 1.0:
        # Gamma(a) = Gamma(a + 1) * U^(1/a) (Marsaglia & Tsang, Sec. 6).
        boost = _u(seed, n) ** (1.0 / a)
        n += 1
        a = a + 1.0
    d = a - 1.0 / 3.0
    c = 1.0 / math.sqrt(9.0 * d)
    while True:
        u1 = _u(seed, n)
        u2 = _u(seed, n + 1)
        u = _u(seed, n + 2)
        n += 3
        x = math.sqrt(-2.0 * math.log(u1)) * math.cos(6.283185307179586 * u2)
        v = 1.0 + c * x
        if v <= 0.0:
            continue
        v = v * v * v
        if u < 1.0 - 0.0331 * x * x * x * x:
            return d * v * boost, n
        if math.log(u) < 0.5 * x * x + d * (1.0 - v + math.log(v)):
            return d * v * boost, n


@numba.njit(inline="always", cache=True)
def beta_draw(seed, n, a, b):
    """One Beta(a, b) variate from uniforms ``n, n + 1, ...``; returns (x, next n)."""
    if a == 1.0 and b == 1.0:
        return _u(seed, n), n + 1
    if a == math.floor(a) and b == math.floor(b) and a + b - 1.0 <= _ORDER:
        # Beta(a, b) is the a-th smallest of a + b - 1 uniforms, and
        # 1 - (b-th smallest) by symmetry; track the r = min(a, b) extreme ones.
        m = int(a + b - 1.0)
        low = a <= b
        r = int(a) if low else int(b)
        t0 = t1 = t2 = t3 = t4 = t5 = 2.0
        for i in range(m):
            x = _u(seed, n + i)
            if not low:
                x = 1.0 - x
            # Branch-free insertion (min/max compile to single instructions);
            # random comparisons would mispredict and cost more than the hashing.
            t0, x = min(t0, x), max(t0, x)
            t1, x = min(t1, x), max(t1, x)
            t2, x = min(t2, x), max(t2, x)
            t3, x = min(t3, x), max(t3, x)
            t4, x = min(t4, x), max(t4, x)
            t5 = min(t5, x)
        n += m
        v = (
            t0
            if r == 1
            else t1
            if r == 2
            else t2
            if r == 3
            else t3
            if r == 4
            else (t4 if r == 5 else t5)
        )
        return (v if low else 1.0 - v), n
    if a == 1.0:
        return -math.expm1(math.log(_u(seed, n)) / b), n + 1
    if b == 1.0:
        return math.exp(math.log(_u(seed, n)) / a), n + 1
    ga, n = _gamma(seed, n, a)
    gb, n = _gamma(seed, n, b)
    return ga / (ga + gb), n


@numba.njit(inline="always", cache=True)
def _seed(key):
    return mix64(np.uint64(key) ^ mix64(np.uint64(STREAM_POLICY) * _G + _G))


@numba.njit(cache=True)
def beta_samples(key, alpha, beta, mask):
    """One posterior sample per arm; ``-inf`` where ``mask`` is False.

    Parameters
    ----------
    key : uint64
    alpha, beta : (K,) float64
    mask : (K,) bool

    Returns
    -------
    (K,) float64
    """
    seed = _seed(key)
    n = 0
    out = np.empty(alpha.shape[0])
    for i in range(alpha.shape[0]):
        if mask[i]:
            out[i], n = beta_draw(seed, n, alpha[i], beta[i])
        else:
            out[i] = -np.inf
    return out
