"""Gittins indices of single states: exact (:func:`gittins_index`, Newton's
method on the state's own lattice) and the Brezzi & Lai (2002) approximation
(:func:`brezzi_lai_index`)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from mabgrasp.bandits.gittins.loops import _newton_many
from mabgrasp.bandits.gittins.params import _check_gamma, _check_params, _horizon
from mabgrasp.errors import check_positive

# --------------------------------------------------------------------------- approximations


@nb.njit(inline="always", cache=True)
def _bl_psi(s):
    """Brezzi & Lai's piecewise fit to the Brownian optimal-stopping boundary."""
    if s <= 0.2:
        return math.sqrt(s / 2.0)
    if s <= 1.0:
        return 0.49 - 0.11 / math.sqrt(s)
    if s <= 5.0:
        return 0.63 - 0.26 / math.sqrt(s)
    if s <= 15.0:
        return 0.77 - 0.58 / math.sqrt(s)
    return math.sqrt(2.0 * math.log(s) - math.log(math.log(s)) - math.log(16.0 * math.pi))


@nb.vectorize(["f8(f8, f8, f8)"], cache=True)
def _bl_index(a, b, gamma):
    """Unchecked Brezzi–Lai index of one state (see :func:`brezzi_lai_index`)."""
    n = a + b
    mu = a / n
    v = mu * (1.0 - mu) / (n + 1.0)
    s = 1.0 / ((n + 1.0) * -math.log(gamma))
    return min(max(mu + math.sqrt(v) * _bl_psi(s), mu), 1.0)


def brezzi_lai_index(
    alpha: np.ndarray | float, beta: np.ndarray | float, gamma: float
) -> np.ndarray:
    """Brezzi & Lai (2002) closed-form approximation of the Gittins index.

    With the Beta posterior's mean ``mu = alpha / n``, ``n = alpha + beta``, its
    variance ``v = mu (1 - mu) / (n + 1)`` and the variance ``mu (1 - mu)`` of one
    Bernoulli observation, the index is approximated by
    ``mu + sqrt(v) * psi(v / (c * mu (1 - mu)))`` with ``c = -log(gamma)``, i.e.
    ``psi(1 / ((n + 1) c))``, where ``psi`` is their piecewise fit to the
    Brownian optimal-stopping boundary. The result is clipped to ``[mu, 1]``,
    the range of true indices (it can exceed 1 for small ``n`` and
    ``gamma -> 1``). Accuracy is a few 1e-3 at small ``n`` and improves with ``n``.

    Parameters
    ----------
    alpha, beta : float or array_like, broadcastable
        Positive Beta parameters.
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    numpy.ndarray, broadcast shape of ``alpha`` and ``beta``
        Approximate indices.
    """
    g = _check_gamma(gamma)
    a = _check_params("alpha", alpha)
    b = _check_params("beta", beta)
    a, b = np.broadcast_arrays(a, b)
    return np.asarray(_bl_index(a, b, g), dtype=np.float64)


# --------------------------------------------------------------------------- exact indices


def gittins_index(
    alpha: np.ndarray | float, beta: np.ndarray | float, gamma: float, *, tol: float = 1e-6
) -> float | np.ndarray:
    """Gittins index of a Bernoulli arm with posterior ``Beta(alpha, beta)``.

    Runs the calibration recursion of :mod:`mabgrasp.bandits.gittins` on the lattice
    ``(alpha + i, beta + j)`` rooted at the state, to depth ``H`` with
    ``gamma**H ~ 2000 tol``, and solves ``D(lam) = 0`` by Newton's method (from
    the posterior mean; every iterate is a lower bound). The result is accurate to
    about ``tol / 10`` and never above the exact index. The cost is ``O(H**2)``
    per distinct state: about 1 ms at ``gamma = 0.99``, 0.2 s at ``0.999``.
    Arrays are evaluated in parallel.

    Parameters
    ----------
    alpha, beta : float or array_like, broadcastable
        Positive, finite (not necessarily integer) Beta parameters.
    gamma : float
        Discount factor in (0, 1).
    tol : float
        Target absolute accuracy (> 0).

    Returns
    -------
    float or numpy.ndarray
        A float for scalar inputs, else an array of the broadcast shape.

    Raises
    ------
    ConfigError
        If ``gamma`` is not in (0, 1), ``alpha`` or ``beta`` is not finite and
        positive, or ``tol`` is not positive.
    """
    g = _check_gamma(gamma)
    check_positive("tol", tol)
    a = _check_params("alpha", alpha)
    b = _check_params("beta", beta)
    scalar = a.ndim == 0 and b.ndim == 0
    a, b = np.broadcast_arrays(a, b)
    pairs = np.stack([a.ravel(), b.ravel()], axis=1)
    uniq, inverse = np.unique(pairs, axis=0, return_inverse=True)
    out = np.empty(uniq.shape[0])
    K = _horizon(g, float(tol))
    _newton_many(
        np.ascontiguousarray(uniq[:, 0]),
        np.ascontiguousarray(uniq[:, 1]),
        g,
        K,
        float(tol) * 1e-3,
        out,
    )
    res = out[inverse.ravel()].reshape(a.shape)
    return float(res) if scalar else res
