"""Bandit policies: which grasp to sample next.

Every policy is a small object with

* ``reset(n_arms, budget)`` at the start of a run,
* ``select(posterior, rng, k) -> (k,) int64`` the next ``k`` arms,
* ``max_batch(posterior) -> int``: how many pulls may be taken before the
  policy must see their rewards (1 for the paper's sequential policies; more
  where the schedule does not depend on the rewards in between),
* ``observe(arms, rewards, posterior)`` after the rewards are known, and
* ``recommend(posterior, rng)``: the current best-arm estimate.

The maths lives in private helpers; :func:`~mabgrasp.bandits.posterior.argmax_random_tie`
is the one tie-break rule for all of them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.bandits._beta import upper_quantile, upper_quantiles
from mabgrasp.bandits._thompson import new_state, ts_choose
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.errors import ConfigError, check_int
from mabgrasp.rng import generator_key

_UNBOUNDED = 1 << 62


class Policy:
    """Base class; see the module docstring for the protocol."""

    name = "policy"

    def reset(self, n_arms: int, budget: int | None = None) -> None:
        self.n_arms = int(n_arms)
        self.budget = budget

    def max_batch(self, posterior: BetaPosterior) -> int:
        return 1

    def select(self, posterior: BetaPosterior, rng: np.random.Generator, k: int = 1) -> np.ndarray:
        raise NotImplementedError

    def observe(self, arms: np.ndarray, rewards: np.ndarray, posterior: BetaPosterior) -> None:
        """Hook called after ``posterior.update(arms, rewards)``."""

    def recommend(self, posterior: BetaPosterior, rng: np.random.Generator) -> int:
        """Best-arm estimate: the highest posterior mean (Laskey et al., Eq. 1)."""
        return posterior.best(rng)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


def _check_k(k: int, n: int) -> int:
    return check_int("k", k, 1)


class UniformAllocation(Policy):
    """Uniform allocation: a uniformly random arm for every pull (Laskey et al., Sec. V-A).

    The schedule ignores the rewards, so any batch size gives the same law.
    """

    name = "uniform"

    def max_batch(self, posterior: BetaPosterior) -> int:
        return _UNBOUNDED

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        return rng.integers(0, posterior.n_arms, size=k, dtype=np.int64)


class IterativePruning(Policy):
    """Iterative pruning (Laskey et al., Sec. V-B).

    Uniform among the surviving arms; every ``period`` pulls the ``fraction``
    of survivors with the lowest sample mean is dropped (at least one arm
    survives). Between pruning points the schedule ignores the rewards, so
    batches up to the next pruning point are exact.

    Parameters
    ----------
    period : int
        Pulls between pruning steps (paper: 1000).
    fraction : float
        Fraction of survivors dropped each time, in (0, 1) (paper: 0.1).
    """

    name = "pruning"

    def __init__(self, period: int = 1000, fraction: float = 0.1) -> None:
        period = check_int("period", period, 1)
        if not 0.0 < fraction < 1.0:
            raise ConfigError(f"fraction must be in (0, 1), got {fraction!r}")
        self.period = period
        self.fraction = float(fraction)

    def reset(self, n_arms, budget=None):
        super().reset(n_arms, budget)
        self.alive = np.ones(self.n_arms, dtype=bool)
        self._since = 0
        self._rng = None

    def max_batch(self, posterior):
        return self.period - self._since

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        self._rng = rng
        idx = np.flatnonzero(self.alive)
        return idx[rng.integers(0, idx.size, size=k)]

    def observe(self, arms, rewards, posterior):
        self._since += len(arms)
        if self._since >= self.period:
            self._since = 0
            self._prune(posterior)

    def _prune(self, posterior):
        idx = np.flatnonzero(self.alive)
        drop = int(math.ceil(self.fraction * idx.size))
        drop = min(drop, idx.size - 1)
        if drop <= 0:
            return
        means = posterior.sample_mean()[idx]
        worst = argmax_random_tie(-means, self._rng, drop)
        self.alive[idx[worst]] = False

    def recommend(self, posterior, rng):
        mean = np.where(self.alive, posterior.mean(), -np.inf)
        return int(argmax_random_tie(mean, rng)[0])


class _IndexedThompson(Policy):
    """Shared machinery: exact Thompson argmaxes from the grouped index of
    :mod:`mabgrasp.bandits._thompson` (no Beta draw per arm per decision)."""

    #: Tail mass behind each single arm's skip bound (see the module).
    delta = 1e-3
    #: Leader probability; 1 is plain Thompson sampling.
    leader_prob = 1.0
    max_tries = 1

    def reset(self, n_arms, budget=None):
        super().reset(n_arms, budget)
        fs, ist, gs, ladder = new_state(self.n_arms)
        self._index, self._index_delta = (fs, ist, gs), self.delta
        # The ladder is a pure function of each state, filled lazily: a cache
        # that checkpoints may leave out (see distributed.coordinator).
        self._ladder = ladder

    def _state(self, posterior):
        index = getattr(self, "_index", None)
        if (index is None or index[0].shape[1] != posterior.n_arms
                or self._index_delta != self.delta):
            self.reset(posterior.n_arms, getattr(self, "budget", None))
        elif getattr(self, "_ladder", None) is None:
            self._ladder = new_state(1)[3]
        return (*self._index, self._ladder)

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        return ts_choose(generator_key(rng), posterior.alpha, posterior.beta, k, -1,
                         *self._state(posterior), self.delta, self.leader_prob, self.max_tries)

    def fused_state(self, posterior) -> tuple:
        """What a fused planning loop needs (:mod:`mabgrasp._fused`): the index
        arrays and ladder, then ``delta``, ``leader_prob`` and ``max_tries``."""
        return (*self._state(posterior), self.delta, self.leader_prob, self.max_tries)


class ThompsonSampling(_IndexedThompson):
    """Thompson sampling (Thompson 1933; Laskey et al., Algorithm 1).

    Draw ``p_k ~ Beta(alpha_k, beta_k)`` for every arm and pull the argmax. With
    ``k > 1`` (batch Thompson), ``k`` independent draws give ``k`` arms. The
    argmax is found without drawing every arm, with exactly the same law (see
    :mod:`mabgrasp.bandits._thompson`).
    """

    name = "thompson"


class TopTwoThompson(_IndexedThompson):
    """Top-two Thompson sampling (Russo, "Simple Bayesian algorithms for best-arm
    identification", COLT 2016).

    With probability ``beta`` pull the Thompson leader; otherwise re-draw until
    a different arm leads and pull that challenger. After ``max_tries``
    re-draws the challenger is the argmax of one more draw over the other arms.

    Parameters
    ----------
    beta : float
        Leader probability in (0, 1); 1/2 by default (Russo's recommendation).
    max_tries : int
        Cap on re-draws for the challenger.
    """

    name = "ttts"

    def __init__(self, beta: float = 0.5, max_tries: int = 100) -> None:
        if not 0.0 < beta < 1.0:
            raise ConfigError(f"beta must be in (0, 1), got {beta!r}")
        max_tries = check_int("max_tries", max_tries, 1)
        self.beta = float(beta)
        self.leader_prob = self.beta
        self.max_tries = max_tries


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

    def __init__(self, c: float = 0.0, refresh: float = 0.02) -> None:
        if c < 0:
            raise ConfigError(f"c must be >= 0, got {c!r}")
        self.c = float(c)
        self.refresh = float(refresh)

    def reset(self, n_arms, budget=None):
        super().reset(n_arms, budget)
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
    return _kl_bounds(np.ascontiguousarray(mean, dtype=np.float64),
                      np.ascontiguousarray(n, dtype=np.float64), float(level), int(iters))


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

    def __init__(self, delta: float = 0.05, alpha: float = 1.1, k1: float = 405.5,
                 refresh: float = 0.01) -> None:
        if not 0.0 < delta < 1.0:
            raise ConfigError(f"delta must be in (0, 1), got {delta!r}")
        self.delta, self.alpha, self.k1, self.refresh = float(delta), alpha, k1, refresh

    def reset(self, n_arms, budget=None):
        super().reset(n_arms, budget)
        self._ub = None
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


class SequentialHalving(Policy):
    """Sequential halving for a fixed budget (Karnin, Koren & Somekh, ICML 2013).

    ``ceil(log2 K)`` rounds; round ``r`` pulls each of its ``|S_r|`` survivors
    ``floor(T / (|S_r| ceil(log2 K)))`` times (at least once), then keeps the
    better half by sample mean. Within a round the schedule is fixed, so the
    whole round may be pulled as one batch. Pulls after the last round go to
    the survivor. Needs the budget ``T`` (the planner passes ``max_pulls``).
    """

    name = "halving"

    def reset(self, n_arms, budget=None):
        super().reset(n_arms, budget)
        if budget is None:
            raise ConfigError("sequential halving needs a pull budget (max_pulls)")
        self.rounds = max(1, math.ceil(math.log2(max(n_arms, 2))))
        self.alive = np.ones(self.n_arms, dtype=bool)
        self._round = 0
        self._start_round()

    def _start_round(self):
        idx = np.flatnonzero(self.alive)
        per = max(1, int(self.budget // (idx.size * self.rounds)))
        self._queue = np.repeat(idx[None, :], per, axis=0).ravel()
        self._pos = 0

    def max_batch(self, posterior):
        return max(1, self._queue.size - self._pos)

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        self._rng = rng
        take = self._queue[self._pos : self._pos + k]
        if take.size < k:
            take = np.concatenate([take, np.repeat(take[-1:] if take.size else
                                                   np.flatnonzero(self.alive)[:1], k - take.size)])
        self._pos += k
        return take.astype(np.int64)

    def observe(self, arms, rewards, posterior):
        if self._pos < self._queue.size:
            return
        idx = np.flatnonzero(self.alive)
        if idx.size > 1 and self._round < self.rounds:
            means = posterior.sample_mean()[idx]
            keep = max(1, int(math.ceil(idx.size / 2)))
            best = argmax_random_tie(means, self._rng, keep)
            self.alive[:] = False
            self.alive[idx[best]] = True
            self._round += 1
        self._start_round()

    def recommend(self, posterior, rng):
        mean = np.where(self.alive, posterior.mean(), -np.inf)
        return int(argmax_random_tie(mean, rng)[0])


class GittinsIndexPolicy(Policy):
    """The Gittins index policy (Gittins 1979; Laskey et al., Sec. V-D).

    Pull the arm with the highest Beta–Bernoulli Gittins index at discount
    ``gamma``; with ``k > 1``, the ``k`` highest (Gittins top-M). Indices come
    from a cached table (:func:`mabgrasp.bandits.gittins.load_table`) and are
    refreshed only for the arms just pulled.

    Parameters
    ----------
    gamma : float
        Discount in (0, 1); the paper uses 0.98.
    table : GittinsTable, optional
        A prebuilt table; loaded (or built and cached) on first use otherwise.
    """

    name = "gittins"

    def __init__(self, gamma: float = 0.98, table=None, cache_dir=None) -> None:
        if not 0.0 < gamma < 1.0:
            raise ConfigError(f"gamma must be in (0, 1), got {gamma!r}")
        self.gamma = float(gamma)
        self.table = table
        self.cache_dir = cache_dir

    def reset(self, n_arms, budget=None):
        super().reset(n_arms, budget)
        if self.table is None:
            from mabgrasp.bandits.gittins import load_table

            self.table = load_table(self.gamma, cache_dir=self.cache_dir)
        self._index = None

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        if self._index is None:
            self._index = np.asarray(self.table.index(posterior.alpha, posterior.beta), float)
        return argmax_random_tie(self._index, rng, k)

    def observe(self, arms, rewards, posterior):
        if self._index is None:
            return
        if len(arms) == 1:
            # The sequential case: one unchecked read, not a vectorised lookup.
            k = int(arms[0])
            self._index[k] = self.table.index_one(float(posterior.alpha[k]),
                                                  float(posterior.beta[k]))
            return
        u = np.unique(arms)
        self._index[u] = self.table.index(posterior.alpha[u], posterior.beta[u])


def make_policy(name: str, **kwargs) -> Policy:
    """Policy by CLI name: uniform, pruning, thompson, gittins, ttts, bayes-ucb,
    kl-lucb, halving."""
    table = {
        "uniform": UniformAllocation,
        "pruning": IterativePruning,
        "thompson": ThompsonSampling,
        "gittins": GittinsIndexPolicy,
        "ttts": TopTwoThompson,
        "bayes-ucb": BayesUCB,
        "kl-lucb": KLLUCB,
        "halving": SequentialHalving,
    }
    if name not in table:
        raise ConfigError(f"unknown policy {name!r}; choose from {', '.join(table)}")
    return table[name](**kwargs)


POLICY_NAMES = ("uniform", "pruning", "thompson", "gittins", "ttts", "bayes-ucb", "kl-lucb",
                "halving")
