"""Best-arm identification policies with confidence bounds: Bayes-UCB and KL-LUCB."""

#: numba cache salt: 3d3f3db2af964e95 (tools/numba_salt.py)
from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.bandits._beta import upper_quantile, upper_quantiles
from mabgrasp.bandits.policies import Policy, _check_k
from mabgrasp.bandits.posterior import argmax_random_tie
from mabgrasp.errors import check_real


class BayesUCB(Policy):
    """Bayes-UCB (Kaufmann, Cappé & Garivier, AISTATS 2012).

    Pull the arm with the highest Beta quantile at level ``1 - 1/(t (log T)^c)``.
    The level moves slowly with ``t``, so all quantiles are recomputed only when
    ``1/t`` has changed by more than ``refresh`` (relative); the pulled arms'
    quantiles are recomputed every step.

    Parameters
    ----------
    c : float
        Exponent of the ``log T`` factor (the authors use 0 in experiments).
    refresh : float
        Relative change of ``1/t`` that triggers a full refresh.
    """

    name = "bayes-ucb"

    state_keys = ("_q", "_level_t")

    def __init__(self, c: float = 0.0, refresh: float = 0.02) -> None:
        self.c = check_real("c", c, 0.0)
        self.refresh = check_real("refresh", refresh, 0.0)

    def prepare(self, context):
        super().prepare(context)
        self._q = None
        self._level_t = 0.0

    def _tail(self, t):
        horizon = max(float(self.budget or t), 2.0)
        return 1.0 / (max(t, 1.0) * math.log(horizon) ** self.c)

    def select(self, posterior, rng, k=1):
        _check_k(k, posterior.n_arms)
        t = posterior.total_pulls + 1
        if self._q is None or t > self._level_t * (1.0 + self.refresh):
            self._level_t = float(t)
            self._q = upper_quantiles(posterior.alpha, posterior.beta, self._tail(t))
        return argmax_random_tie(self._q, rng, 1)

    def observe(self, arms, rewards, posterior):
        if self._q is not None:
            tail = self._tail(self._level_t)
            for k in {int(a) for a in arms}:
                self._q[k] = upper_quantile(posterior.alpha[k], posterior.beta[k], tail, 0.0, 1.0)


@numba.njit(inline="always", cache=True)
def _kl_bernoulli(p, q):
    p = min(max(p, 1e-15), 1.0 - 1e-15)
    q = min(max(q, 1e-15), 1.0 - 1e-15)
    return p * math.log(p / q) + (1.0 - p) * math.log((1.0 - p) / (1.0 - q))


@numba.njit(cache=True)
def _kl_bounds(mean, n, level, iters):
    low = np.empty(mean.shape[0])
    high = np.empty(mean.shape[0])
    for i in range(mean.shape[0]):
        radius = level / max(n[i], 1e-300)
        p = mean[i]
        lo, hi = p, 1.0
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if _kl_bernoulli(p, mid) <= radius:
                lo = mid
            else:
                hi = mid
        high[i] = lo
        lo, hi = 0.0, p
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            if _kl_bernoulli(p, mid) <= radius:
                hi = mid
            else:
                lo = mid
        low[i] = hi
    return low, high


def kl_bounds(mean: np.ndarray, n: np.ndarray, level: float, iters: int = 40):
    """KL confidence bounds ``{q : n d(mean, q) <= level}`` by bisection.

    Parameters
    ----------
    mean : (K,) float
        Empirical means.
    n : (K,) float
        Pull counts (``> 0``).
    level : float
        Exploration rate ``beta(t, delta)``.

    Returns
    -------
    low, high : (K,) float
    """
    return _kl_bounds(
        np.ascontiguousarray(mean, dtype=np.float64),
        np.ascontiguousarray(n, dtype=np.float64),
        float(level),
        int(iters),
    )


class KLLUCB(Policy):
    """KL-LUCB (Kaufmann & Kalyanakrishnan, "Information complexity in bandit
    subset selection", COLT 2013), for the single best arm.

    After one pull of every arm, each round pulls the empirical leader and the
    other arm with the highest KL upper bound, with exploration rate
    ``log(k1 K t^alpha / delta)`` (their Theorem 1: ``alpha = 1.1``,
    ``k1 = 405.5``). All bounds are recomputed when that rate moved by more
    than ``refresh``; the two pulled arms' bounds every round.

    Parameters
    ----------
    delta : float
        Confidence parameter in (0, 1).
    """

    name = "kl-lucb"

    state_keys = ("_ub", "_rate", "_all_pulled", "_t")

    def __init__(
        self, delta: float = 0.05, alpha: float = 1.1, k1: float = 405.5, refresh: float = 0.01
    ) -> None:
        self.delta = check_real("delta", delta, 0.0, 1.0, low_open=True, high_open=True)
        self.alpha = check_real("alpha", alpha, 1.0, low_open=True)
        self.k1 = check_real("k1", k1, 0.0, low_open=True)
        self.refresh = check_real("refresh", refresh, 0.0)

    def prepare(self, context):
        super().prepare(context)
        self._ub = None
        self._t = 0
        self._rate = 0.0
        # Pull counts only grow during a run: once every arm has one, stop looking.
        self._all_pulled = False

    def _unpulled(self, posterior):
        if self._all_pulled:
            return np.zeros(0, dtype=np.int64)
        idx = np.flatnonzero(posterior.pulls == 0)
        self._all_pulled = idx.size == 0
        return idx

    def _rate_at(self, t):
        return math.log(self.k1 * self.n_arms * max(t, 1) ** self.alpha / self.delta)

    def max_batch(self, posterior):
        unpulled = self._unpulled(posterior).size
        return unpulled if unpulled else 2

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        unpulled = self._unpulled(posterior)
        if unpulled.size:
            return rng.permutation(unpulled)[:k]
        if posterior.n_arms == 1:
            return np.zeros(min(k, 1), dtype=np.int64)
        if self._ub is None:
            self._t = posterior.total_pulls
        rate = self._rate_at(self._t)
        mean = posterior.sample_mean()
        if self._ub is None or rate > self._rate * (1.0 + self.refresh):
            self._rate = rate
            _, self._ub = kl_bounds(mean, posterior.pulls, rate)
        leader = int(argmax_random_tie(mean, rng)[0])
        ub = self._ub
        saved, ub[leader] = ub[leader], -np.inf
        challenger = int(argmax_random_tie(ub, rng)[0])
        ub[leader] = saved
        return np.array([leader, challenger][:k], dtype=np.int64)

    def observe(self, arms, rewards, posterior):
        if self._ub is not None:
            self._t += len(arms)
            u = np.unique(arms)
            n = posterior.alpha[u] + posterior.beta[u] - posterior.alpha0 - posterior.beta0
            _, self._ub[u] = kl_bounds(posterior.sample_mean(u), n, self._rate)
