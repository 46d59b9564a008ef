"""numba kernels of the calibration recursion (see :mod:`mabgrasp.bandits.gittins`).

Backward sweeps of the lattice at one retirement rate (:func:`_row`,
:func:`_terminal`, :func:`_root_dt`), Newton's method on ``D(lam)`` for single
states (:func:`_newton_index`; many states in parallel, :func:`_newton_many`)
and the table build's sweeps over a grid of rates (:func:`_calib_one`, in
parallel :func:`_calib_block`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

# fastmath without "nnan"/"ninf": the kernels compare against sentinels and must
# keep IEEE semantics there; reassociation and contraction are what speed them up.
_FASTMATH_FLAGS = ("nsz", "arcp", "contract", "afn", "reassoc")


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS), inline="always")
def _row(base, nk, gamma, lam, m, W, TP):
    """Update ``m`` states of one diagonal in place.

    ``W``/``TP`` are views starting at the first state to update, whose
    success probability is ``base * nk``. State ``i`` reads its children ``i``
    (failure) and ``i + 1`` (success) on the previous diagonal before slot ``i``
    is overwritten, so one buffer suffices. The loop runs from 0 over views
    because LLVM generated code ~5x slower for a loop with a variable start.
    """
    for i in range(m):
        p = (base + i) * nk
        w0 = W[i]
        w1 = W[i + 1]
        t0 = TP[i]
        t1 = TP[i + 1]
        d = p * (1.0 + gamma * (w1 - w0)) + (gamma * w0 - lam)
        t = 1.0 + gamma * (t0 + p * (t1 - t0))
        pos = d > 0.0
        W[i] = d if pos else 0.0
        TP[i] = t if pos else 0.0


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS), inline="always")
def _row_keep(base, nk, gamma, lam, m, W, TP, Draw, Traw):
    """:func:`_row` that also keeps the raw ``D`` and ``T`` (``Draw``, ``Traw``)."""
    for i in range(m):
        p = (base + i) * nk
        w0 = W[i]
        w1 = W[i + 1]
        t0 = TP[i]
        t1 = TP[i + 1]
        d = p * (1.0 + gamma * (w1 - w0)) + (gamma * w0 - lam)
        t = 1.0 + gamma * (t0 + p * (t1 - t0))
        pos = d > 0.0
        W[i] = d if pos else 0.0
        TP[i] = t if pos else 0.0
        Draw[i] = d
        Traw[i] = t


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _terminal(a0, n0, gamma, lam, K, W, TP):
    """Fill diagonal K with the no-more-learning values; return the first index
    with ``D > 0`` (``K + 1`` if none)."""
    inv = 1.0 / (1.0 - gamma)
    nk = 1.0 / (n0 + K)
    start = K + 1
    for i in range(K + 1):
        d = ((a0 + i) * nk - lam) * inv
        if d > 0.0:
            W[i] = d
            TP[i] = inv
            if start > K:
                start = i
        else:
            W[i] = 0.0
            TP[i] = 0.0
    W[K + 1] = 0.0
    TP[K + 1] = 0.0
    return start


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _first_positive(W, s0, k):
    for i in range(s0, k + 1):
        if W[i] > 0.0:
            return i
    return k + 1


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _root_dt(a0, b0, gamma, lam, K, W, TP, Draw, Traw):
    """``(D, T)`` at the root of the lattice ``(a0 + i, b0 + j)``, ``i + j <= K``."""
    n0 = a0 + b0
    start = _terminal(a0, n0, gamma, lam, K, W, TP)
    for k in range(K - 1, 0, -1):
        s0 = max(start - 1, 0)
        _row(a0 + s0, 1.0 / (n0 + k), gamma, lam, k + 1 - s0, W[s0:], TP[s0:])
        start = _first_positive(W, s0, k)
    if start > 1:
        # Both children retire, so D = p - lam and one pull is all there is.
        return a0 / n0 - lam, 1.0
    _row_keep(a0, 1.0 / n0, gamma, lam, 1, W, TP, Draw, Traw)
    return Draw[0], Traw[0]


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _newton_index(a0, b0, gamma, K, step_tol):
    """Gittins index of the lattice root by Newton's method on ``D(lam)``.

    Each step jumps to the root of the tangent, a lower bound, so the iterates
    increase monotonically to ``G``; ``D`` is piecewise linear, hence the
    iteration ends after finitely many steps.
    """
    W = np.empty(K + 2)
    TP = np.empty(K + 2)
    Draw = np.empty(K + 2)
    Traw = np.empty(K + 2)
    lam = a0 / (a0 + b0)
    for _ in range(200):
        d, t = _root_dt(a0, b0, gamma, lam, K, W, TP, Draw, Traw)
        step = d / t
        if step <= step_tol:
            if step > 0.0:
                lam += step
            break
        lam += step
    return lam


@nb.njit(cache=True, parallel=True)
def _newton_many(a0, b0, gamma, K, step_tol, out):
    for j in nb.prange(a0.shape[0]):
        out[j] = _newton_index(a0[j], b0[j], gamma, K, step_tol)


@nb.njit(cache=True, fastmath=set(_FASTMATH_FLAGS))
def _calib_one(gamma, lams, g, K, R, W, TP, Draw, Traw, lb2, kL, DL, kR, DR):
    """One sweep of the (1, 1)-rooted lattice at rate ``lams[g]``; update the
    bracket records of the states on diagonals ``2 .. R + 2``."""
    lam = lams[g]
    # Two rates ahead, so that the half grid (one parity) is bracketed as well.
    lam_next = lams[g + 2] if g + 2 < lams.shape[0] else 2.0
    par = g & 1
    start = _terminal(1.0, 2.0, gamma, lam, K, W, TP)
    for k in range(K - 1, -1, -1):
        s0 = max(start - 1, 0)
        nk = 1.0 / (2.0 + k)
        if k > R:
            _row(1.0 + s0, nk, gamma, lam, k + 1 - s0, W[s0:], TP[s0:])
        else:
            _row_keep(1.0 + s0, nk, gamma, lam, k + 1 - s0, W[s0:], TP[s0:], Draw[s0:], Traw[s0:])
            # Only the grid rates that bracket G(x) matter (the tangent error
            # grows monotonically away from G), and G >= p, so states with
            # p > lam_next can wait for a later rate.
            i_hi = min(k, int(lam_next * (2.0 + k)))
            off = k * (k + 1) // 2
            for i in range(s0, i_hi + 1):
                j = off + i
                d = Draw[i]
                c = lam + d / Traw[i]
                if c > lb2[par, j]:
                    lb2[par, j] = c
                if d > 0.0:
                    kL[j] = g
                    DL[j] = d
                elif kR[j] < 0:
                    kR[j] = g
                    DR[j] = d
        start = _first_positive(W, s0, k)


@nb.njit(cache=True, parallel=True)
def _calib_block(gamma, lams, lo, hi, K, R, W, TP, Draw, Traw, lb2, kL, DL, kR, DR):
    # Rates are dealt round-robin so that each worker sees increasing rates
    # (the bracket records rely on it) and the work, which shrinks with lam,
    # stays balanced.
    nt = W.shape[0]
    for t in nb.prange(nt):
        for g in range(lo + t, hi, nt):
            _calib_one(
                gamma,
                lams,
                g,
                K,
                R,
                W[t],
                TP[t],
                Draw[t],
                Traw[t],
                lb2[t],
                kL[t],
                DL[t],
                kR[t],
                DR[t],
            )
