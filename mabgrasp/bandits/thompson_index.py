"""Exact Thompson argmax without one Beta draw per arm (numba).

Thompson sampling (Laskey et al., Algorithm 1) needs only the *argmax* of one
independent draw ``p_k ~ Beta(alpha_k, beta_k)`` per arm, not the draws. At
K = 1000 even a 30 ns draw makes 30 us a decision, so this module finds the
argmax with the same law and far less work. Start from one arm's draw
``x*``; every other unit (a group of arms or a single arm) then either beats
the running maximum ``x*`` or is known not to, by *thinning*: with ``P(unit >
x*) <= B`` known cheaply, one uniform ``u`` settles it when ``u >= B``; only
when ``u < B`` is the exact probability computed, and when ``u`` falls below
it the unit's draw is its exact conditional law above ``x*``, by inversion
with the same ``u``.

* **Arms that share a state.** Arms with the same small integer state
  ``(a, b)`` (``a + b <= 64``: early in a run almost every arm) form a group of
  ``m`` i.i.d. Beta(a, b) variates whose maximum exceeds ``x*`` with
  probability ``1 - (1 - g)^m``, ``g = P(p > x*)`` a binomial tail. The bound
  ``B = m 2^-j`` comes from a lazily built per-state ladder of quantiles at
  tails ``2^-j``: the one rung looked at is the lowest ``j`` with ``B <= u``.
  A winning group's maximum goes to a uniformly random member.
* **Arms with a state of their own** keep ``q_k``, an upper bound on their
  ``1 - delta`` quantile, refreshed when they change: an arm with ``q_k >= x*``
  is drawn in full, otherwise ``B = delta``.

Every unit's draw is therefore either made or known to lie below the running
maximum, which only grows, so the argmax has exactly the Thompson law. The
index is re-synchronised with the posterior arrays at every call (a compare of
``(K,)`` arrays), so it never goes stale whoever updates the posterior.

Tails and quantiles come from :mod:`mabgrasp.bandits._beta`; the packed state
and its bookkeeping from :mod:`mabgrasp.bandits.thompson_state`.
"""

#: numba cache salt: fb920600d60f6dfc (tools/numba_salt.py)
from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.bandits._beta import (
    _normal_start,
    _quantile,
    upper_quantile,
    upper_tail,
)
from mabgrasp.bandits._draws import _seed, _u, beta_draw
from mabgrasp.bandits.thompson_state import (
    _ACTIVE,
    _CA,
    _CB,
    _DECISIONS,
    _GHEAD,
    _GNEXT,
    _GROUP,
    _GSIZE,
    _KIND,
    _LADDER,
    _LAST,
    _META,
    _NACT,
    _NSOLO,
    _Q,
    _Q0,
    _S,
    _SCRATCH,
    _SETTLE,
    _SLIST,
    _TOUCH,
    _index_arm,
    _state_id,
    _sync,
)

#: A called (not IR-inlined) copy of the draw: inlining it at every call site
#: multiplies the compile time.
_draw = numba.njit(cache=True)(beta_draw.py_func)


#: "No arm", typed like an arm index: a literal -1 (or a literal 0 counter)
#: at a call site would compile its own copy of the large functions below.
_NO_ARM = np.int64(-1)


@numba.njit(cache=True)
def _solo_bound(a, b, delta, x0):
    """An upper bound on the ``1 - delta`` quantile of Beta(a, b), by Newton
    from ``x0`` (the arm's previous bound is a close start)."""
    # Aim a little beyond the quantile (1e-6 relative in probability, far above
    # the tail's rounding error), then certify it.
    x, t = _quantile(a, b, delta * (1.0 - 1e-6), 0.0, 1.0, x0)
    step = 1e-9
    while x < 1.0 and t > delta:
        x = min(1.0, x + step)
        step *= 4.0
        t = upper_tail(a, b, x)
    return x


@numba.njit(cache=True)
def _rung(ladder, s, a, b, j):
    """Rung ``j`` of state ``s``: an upper bound on the quantile at tail 2^-j.

    A pure function of ``(a, b, j)`` (the Newton start depends on nothing
    else), so a ladder rebuilt from scratch, as after a checkpoint restore,
    holds the same values.
    """
    x = ladder[s, j]
    if x != x:
        g = 0.5**j
        x = _solo_bound(a, b, g, _normal_start(a, b, g))
        ladder[s, j] = x
    return x


#: 2^j, j = 0 ... 63: ``u 2^j`` is exact, so comparisons with it are too.
_POW2 = np.ldexp(1.0, np.arange(64))


@numba.njit(inline="always", cache=True)
def _skip_rung(m, u):
    """The smallest ``j`` in 0 ... 63 with ``m 2^-j <= u`` (63 if none below).

    ``frexp`` gives it to within one; exact comparisons settle it (~7 ns,
    against ~19 ns through ``log2`` and ``ldexp``, which are library calls:
    this runs once per group and draw).
    """
    j = min(max(math.frexp(m / u)[1], 0), 63)
    while j > 0 and u * _POW2[j - 1] >= m:
        j -= 1
    while j < 63 and u * _POW2[j] < m:
        j += 1
    return j


@numba.njit(cache=True)
def _pick_member(gs, ist, s, r, start, exclude):
    """The ``r``-th member of group ``s``, not counting ``start`` or ``exclude``."""
    i = gs[_GHEAD, s]
    while True:
        if i != start and i != exclude:
            if r == 0:
                return i
            r -= 1
        i = ist[_GNEXT, i]


@numba.njit(cache=True)
def _one_argmax(seed, n, alpha, beta, fs, ist, gs, ladder, delta, exclude):
    k_arms = alpha.shape[0]
    meta = gs[_META]
    meta[_DECISIONS] += 1
    kind = ist[_KIND]
    q = fs[_Q]
    start = meta[_LAST]
    if start == exclude or start < 0 or start >= k_arms:
        start = (exclude + 1) % k_arms
    best, n = _draw(seed, n, alpha[start], beta[start])
    arg = start
    for t in range(meta[_NSOLO]):
        i = ist[_SLIST, t]
        if i == start or i == exclude:
            continue
        if q[i] >= best:
            x, n = _draw(seed, n, alpha[i], beta[i])
            if x > best:
                best = x
                arg = i
            if q[i] == np.inf and meta[_DECISIONS] - ist[_TOUCH, i] > _SETTLE:
                x0 = fs[_Q0, i] if fs[_Q0, i] > 0.0 else alpha[i] / (alpha[i] + beta[i])
                q[i] = _solo_bound(alpha[i], beta[i], delta, x0)
                fs[_Q0, i] = q[i]
            continue
        u = _u(seed, n)
        n += 1
        # P(p_i > best) <= delta; below that, only the exact tail decides.
        if u >= delta or u >= upper_tail(alpha[i], beta[i], best):
            continue
        # Given p_i > best, P(p_i > x) = u is the conditional law by inversion.
        best = _quantile(alpha[i], beta[i], u, best, 1.0, 0.5 * (best + 1.0))[0]
        arg = i
    # The groups of start and exclude have one member fewer to consider.
    s_start = _state_id(alpha[start], beta[start]) if kind[start] == _GROUP else -1
    s_excl = -1
    if exclude >= 0 and kind[exclude] == _GROUP:
        s_excl = _state_id(alpha[exclude], beta[exclude])
    for t in range(meta[_NACT]):
        s = gs[_ACTIVE, t]
        m = gs[_GSIZE, s] - (s == s_start) - (s == s_excl)
        if m <= 0:
            continue
        a = float(s // _S + 1)
        b = float(s % _S + 1)
        u = _u(seed, n)
        n += 1
        # Skip when P(max > best) <= m 2^-j <= u for a rung j at or below best
        # (exact for any such rung). One look at the lowest j with m 2^-j <= u
        # decides as the former search for the highest rung at or below best
        # did, the rungs being non-decreasing in j (tested; bar <= 1e-10 at
        # rungs 46-47 of three states). That search walked ~12 rungs per group
        # and call when best jumped, as between a top-two leader's draw and a
        # challenger's draw without the leader: 4x the argmax's own cost.
        j = _skip_rung(m, u)
        if j < _LADDER and _rung(ladder, s, a, b, j) <= best:
            continue
        g = upper_tail(a, b, best)
        # The group's maximum beats best with probability 1 - (1 - g)^m.
        if g <= 0.0 or u >= -math.expm1(m * math.log1p(-g)):
            continue
        # Its value x has P(max > x) = u: one member's tail is 1 - (1 - u)^(1/m).
        best = upper_quantile(a, b, min(-math.expm1(math.log1p(-u) / m), g), best, 1.0)
        # min(): the stream's uniforms can round to 1.0 (probability 2^-53).
        arg = _pick_member(gs, ist, s, min(int(_u(seed, n) * m), m - 1), start, exclude)
        n += 1
    return arg, n


@numba.njit(cache=True)
def _decide(seed, n, alpha, beta, fs, ist, gs, ladder, delta, leader_prob, max_tries):
    """One Thompson decision (``leader_prob >= 1``) or one top-two Thompson
    decision (Russo 2016): the leader with probability ``leader_prob``, else
    the first re-draw whose argmax differs (after ``max_tries`` re-draws, the
    argmax of one more draw over the other arms; ``max_tries = 0`` goes straight
    to it)."""
    arg, n = _one_argmax(seed, n, alpha, beta, fs, ist, gs, ladder, delta, _NO_ARM)
    gs[_META, _LAST] = arg
    if leader_prob >= 1.0 or alpha.shape[0] == 1:
        return arg, n
    u = _u(seed, n)
    n += 1
    if u < leader_prob:
        return arg, n
    for _ in range(max_tries):
        c, n = _one_argmax(seed, n, alpha, beta, fs, ist, gs, ladder, delta, _NO_ARM)
        if c != arg:
            return c, n
    return _one_argmax(seed, n, alpha, beta, fs, ist, gs, ladder, delta, arg)


@numba.njit(cache=True)
def ts_choose(
    key, alpha, beta, n_draws, exclude, fs, ist, gs, ladder, delta, leader_prob=1.0, max_tries=100
):
    """Arms chosen by ``n_draws`` independent Thompson (or top-two) decisions.

    Parameters
    ----------
    key : uint64
        Stream key of this call.
    alpha, beta : (K,) float64
        Posterior parameters.
    n_draws : int
    exclude : int
        An arm that may not be chosen (``-1`` for none; needs ``K >= 2``);
        plain Thompson only.
    fs, ist, gs, ladder : arrays from :func:`new_state`
        The grouped index, updated in place.
    delta : float
        Tail mass behind each single arm's bound ``q``.
    leader_prob : float
        Below 1, top-two Thompson with this leader probability.
    max_tries : int

    Returns
    -------
    (n_draws,) int64
    """
    _sync(alpha, beta, fs, ist, gs)
    seed = _seed(key)
    n = np.int64(0)
    out = np.empty(n_draws, dtype=np.int64)
    for d in range(n_draws):
        if exclude >= 0:
            arg, n = _one_argmax(seed, n, alpha, beta, fs, ist, gs, ladder, delta, exclude)
            gs[_META, _LAST] = arg
        else:
            arg, n = _decide(
                seed, n, alpha, beta, fs, ist, gs, ladder, delta, leader_prob, max_tries
            )
        out[d] = arg
    return out


# -- the fused form (:mod:`mabgrasp.bandits.fused_form`) on a
# :class:`~mabgrasp.bandits.thompson.ThompsonIndex`, the state first.
@numba.njit(inline="always", cache=True)
def index_start(index, key, alpha, beta):
    """Bring ``index`` in line with the posterior and return the draw stream's
    seed for ``key`` (the start of a run of :func:`index_decide` calls)."""
    _sync(alpha, beta, index.fs, index.ist, index.gs)
    return _seed(key)


@numba.njit(inline="always", cache=True)
def index_decide(index, seed, n, alpha, beta):
    """One Thompson (or top-two) decision; returns ``(arm, next n)``, ``n``
    being the position in the draw stream ``seed``."""
    return _decide(
        seed,
        n,
        alpha,
        beta,
        index.fs,
        index.ist,
        index.gs,
        index.ladder,
        index.delta,
        index.leader_prob,
        index.max_tries,
    )


@numba.njit(inline="always", cache=True)
def index_update(index, arm, r, alpha, beta):
    """Re-index ``arm`` after its posterior ``(alpha[arm], beta[arm])`` counted ``r``."""
    _index_arm(arm, alpha[arm], beta[arm], index.fs, index.ist, index.gs)


@numba.njit(inline="always", cache=True)
def resync_arms(index, alpha, beta, arms, lo, hi):
    """Re-index those of ``arms[lo:hi]`` ((n,) int, distinct) whose states in
    ``alpha, beta`` ((K,) float64) differ from the index's, in arm order, as
    :func:`ts_choose`'s full compare would when only they changed."""
    ca, cb = index.fs[_CA], index.fs[_CB]
    moved = index.ist[_SCRATCH]
    n_moved = 0
    for t in range(lo, hi):
        j = arms[t]
        if alpha[j] != ca[j] or beta[j] != cb[j]:
            # Insertion in arm order (rows are short; usually 0-3 move).
            q = n_moved
            while q > 0 and moved[q - 1] > j:
                moved[q] = moved[q - 1]
                q -= 1
            moved[q] = j
            n_moved += 1
    for q in range(n_moved):
        j = moved[q]
        _index_arm(j, alpha[j], beta[j], index.fs, index.ist, index.gs)
