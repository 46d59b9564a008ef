"""The packed state of the Thompson index (:mod:`mabgrasp.bandits.thompson_index`).

Arms with the same small integer posterior state ``(a, b)`` are linked into one
group per state; the others are *solo* arms with a bound of their own. This
module holds the layout of the packed arrays, their creation, and the
bookkeeping that keeps them in line with the posterior arrays: moving an arm
between groups and the solo list in O(1), and finding the arms whose state
changed since the last call. The decision law itself (the thinning argmax) is
in :mod:`mabgrasp.bandits.thompson_index`.
"""

#: numba cache salt: 16c462b564fb2851 (tools/numba_salt.py)
from __future__ import annotations

import numba
import numpy as np

from mabgrasp.bandits._beta import _BINOMIAL, _binomial

#: States ``(a, b)`` with integer ``a, b >= 1`` and ``a + b <= _S`` are grouped.
_S = _BINOMIAL
_NONE, _GROUP, _SOLO = 0, 1, 2
#: Rungs of the per-state ladder: quantile bounds at tails 2^-1 ... 2^-47.
_LADDER = 48
# Rows of the packed state arrays.
_CA, _CB, _Q, _Q0 = 0, 1, 2, 3
_KIND, _GNEXT, _GPREV, _SLIST, _SPOS, _SCRATCH, _TOUCH = 0, 1, 2, 3, 4, 5, 6
_GHEAD, _GSIZE, _ACTIVE, _APOS, _RUNG, _META = 0, 1, 2, 3, 4, 5
# Slots of the meta row.
_NACT, _NSOLO, _LAST, _DECISIONS = 0, 1, 2, 3
#: Decisions an arm must go unchanged before its bound is computed: arms
#: pulled often (the leaders) are simply drawn in full.
_SETTLE = 16


def new_state(n_arms: int) -> tuple:
    """Fresh packed arrays for :func:`ts_choose` (nothing indexed yet).

    Returns
    -------
    fs : (4, K) float64
        Indexed alpha, beta, each solo arm's bound ``q`` (``inf`` until it has
        settled) and its last finite bound (a start for the next).
    ist : (7, K) int64
        Kind, group links (next, previous), solo list and positions, scratch,
        and the decision count at the arm's last change.
    gs : (6, S*S) int64
        Group heads and sizes, active groups and positions, a row no longer
        used (it held each state's last ladder rung; kept so that saved states
        keep their shape), and a meta row.
    ladder : (S*S, 48) float64
        Per state, upper bounds on the quantiles at tails ``2^-j`` (NaN until
        needed; rung 0 is 0).
    """
    k = int(n_arms)
    fs = np.zeros((4, k))
    fs[:2] = np.nan
    ist = np.full((7, k), -1, np.int64)
    ist[_KIND] = _NONE
    gs = np.full((6, _S * _S), -1, np.int64)
    gs[_GSIZE] = 0
    gs[_RUNG] = 0
    gs[_META, :4] = 0
    ladder = np.full((_S * _S, _LADDER), np.nan)
    ladder[:, 0] = 0.0
    return fs, ist, gs, ladder


@numba.njit(cache=True)
def _is_group_state(a, b):
    # Groups use the binomial-sum tail, so they are the binomial states.
    return a >= 1.0 and b >= 1.0 and _binomial(a, b)


@numba.njit(cache=True)
def _state_id(a, b):
    return int(a - 1.0) * _S + int(b - 1.0)


@numba.njit(cache=True)
def _push(items, pos, item, meta, slot):
    """Append ``item`` to the position-indexed list ``items`` (length ``meta[slot]``)."""
    items[meta[slot]] = item
    pos[item] = meta[slot]
    meta[slot] += 1


@numba.njit(cache=True)
def _swap_remove(items, pos, item, meta, slot):
    """Remove ``item`` from that list in O(1): the last item takes its place."""
    p = pos[item]
    last = items[meta[slot] - 1]
    items[p] = last
    pos[last] = p
    pos[item] = -1
    meta[slot] -= 1


@numba.njit(cache=True)
def _unindex(i, fs, ist, gs):
    kind = ist[_KIND]
    if kind[i] == _GROUP:
        s = _state_id(fs[_CA, i], fs[_CB, i])
        nx, pv = ist[_GNEXT, i], ist[_GPREV, i]
        if pv >= 0:
            ist[_GNEXT, pv] = nx
        else:
            gs[_GHEAD, s] = nx
        if nx >= 0:
            ist[_GPREV, nx] = pv
        gs[_GSIZE, s] -= 1
        if gs[_GSIZE, s] == 0:
            _swap_remove(gs[_ACTIVE], gs[_APOS], s, gs[_META], _NACT)
    elif kind[i] == _SOLO:
        _swap_remove(ist[_SLIST], ist[_SPOS], i, gs[_META], _NSOLO)
    kind[i] = _NONE


@numba.njit(cache=True)
def _index_arm(i, a, b, fs, ist, gs):
    """(Re-)index arm ``i`` at state ``(a, b)``."""
    _unindex(i, fs, ist, gs)
    fs[_CA, i] = a
    fs[_CB, i] = b
    if _is_group_state(a, b):
        s = _state_id(a, b)
        h = gs[_GHEAD, s]
        ist[_GNEXT, i] = h
        ist[_GPREV, i] = -1
        if h >= 0:
            ist[_GPREV, h] = i
        gs[_GHEAD, s] = i
        if gs[_GSIZE, s] == 0:
            _push(gs[_ACTIVE], gs[_APOS], s, gs[_META], _NACT)
        gs[_GSIZE, s] += 1
        ist[_KIND, i] = _GROUP
    else:
        # The bound waits until the arm settles (see _SETTLE).
        fs[_Q, i] = np.inf
        ist[_TOUCH, i] = gs[_META, _DECISIONS]
        _push(ist[_SLIST], ist[_SPOS], i, gs[_META], _NSOLO)
        ist[_KIND, i] = _SOLO


@numba.njit(cache=True)
def _sync(alpha, beta, fs, ist, gs):
    ca = fs[_CA]
    cb = fs[_CB]
    changed = ist[_SCRATCH]
    n_changed = 0
    k_arms = alpha.shape[0]
    # Usually one arm or none has changed since the last call: test blocks with
    # a vectorisable reduction and look inside only the blocks that differ.
    for lo in range(0, k_arms, 64):
        hi = min(lo + 64, k_arms)
        diff = False
        for i in range(lo, hi):
            diff |= (alpha[i] != ca[i]) | (beta[i] != cb[i])
        if diff:
            for i in range(lo, hi):
                if alpha[i] != ca[i] or beta[i] != cb[i]:
                    changed[n_changed] = i
                    n_changed += 1
    for c in range(n_changed):
        i = changed[c]
        _index_arm(i, alpha[i], beta[i], fs, ist, gs)
