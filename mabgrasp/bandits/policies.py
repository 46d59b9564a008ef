"""Bandit policies: which grasp to sample next.

Every policy is a small object with

* ``prepare(context)`` at the start of a run (a :class:`~mabgrasp.bandits.context.PolicyContext`:
  arm count, budget, grasp features, seed; ``reset(n_arms, budget)`` is the short form),
* ``select(posterior, rng, k) -> (k,) int64`` the next ``k`` arms,
* ``max_batch(posterior) -> int``: how many pulls may be taken before the
  policy must see their rewards (1 for the paper's sequential policies; more
  where the schedule does not depend on the rewards in between),
* ``observe(arms, rewards, posterior)`` after the rewards are known, and
* ``recommend(posterior, rng)``: the current best-arm estimate, and
* ``state_dict()`` / ``load_state_dict(state)``: the run state as plain arrays and
  numbers (botorch's pattern), all a checkpoint needs besides the posterior and
  the policy's constructor arguments. Caches that are pure functions of the
  posterior are left out and rebuilt.

Draws a policy makes outside ``select`` (pruning's and halving's tie-breaks) come
from its own stream, seeded by the context, never from a generator kept from
``select``. Names are registered in :mod:`mabgrasp.bandits.registry`.

The maths lives in private helpers; :func:`~mabgrasp.bandits.posterior.argmax_random_tie`
is the one tie-break rule for all of them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.bandits._beta import upper_quantile, upper_quantiles
from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.bandits.thompson_index import ThompsonIndex, new_state, ts_choose
from mabgrasp.errors import ConfigError, check_int, check_real
from mabgrasp.rng import TAG_POLICY_OWN, generator, generator_key

_UNBOUNDED = 1 << 62


class Policy:
    """Base class; see the module docstring for the protocol."""

    name = "policy"
    #: Run-state attribute names that :meth:`state_dict` carries.
    state_keys: tuple[str, ...] = ()
    #: Shared options (``gamma``, ...) this policy takes from a front end; see
    #: :func:`mabgrasp.bandits.registry.make_policy_with`.
    options: tuple[str, ...] = ()

    def prepare(self, context: PolicyContext) -> None:
        """Start a run on the problem ``context`` describes (all run state fresh)."""
        self.context = context
        self.n_arms = context.n_arms
        self.budget = context.budget

    def reset(self, n_arms: int, budget: int | None = None, seed: int = 0) -> None:
        """:meth:`prepare` with a context of ``n_arms`` arms and no grasp features."""
        self.prepare(PolicyContext(n_arms, budget, seed=seed))

    def state_dict(self) -> dict:
        """The run state: arrays (copied) and plain numbers, keyed by name."""
        out = {}
        for k in self.state_keys:
            v = getattr(self, k)
            out[k] = v.copy() if isinstance(v, np.ndarray) else v
        return out

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output on a policy prepared for the same problem."""
        missing = set(self.state_keys) - set(state)
        extra = set(state) - set(self.state_keys)
        if missing or extra:
            raise ConfigError(f"{self.name} state: missing {sorted(missing)}, "
                              f"unexpected {sorted(extra)}")
        for k in self.state_keys:
            v = state[k]
            setattr(self, k, v.copy() if isinstance(v, np.ndarray) else v)

    def _own_rng(self) -> np.random.Generator:
        """The policy's own stream (draws outside ``select``), from the context seed."""
        return generator(self.context.seed, TAG_POLICY_OWN)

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

    state_keys = ("alive", "_since", "_rng_state")

    def prepare(self, context):
        super().prepare(context)
        self.alive = np.ones(self.n_arms, dtype=bool)
        self._since = 0
        self._rng = self._own_rng()

    @property
    def _rng_state(self) -> dict:
        return self._rng.bit_generator.state

    @_rng_state.setter
    def _rng_state(self, state: dict) -> None:
        self._rng.bit_generator.state = state

    def max_batch(self, posterior):
        return self.period - self._since

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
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
    :mod:`mabgrasp.bandits.thompson_index` (no Beta draw per arm per decision)."""

    #: Tail mass behind each single arm's skip bound (see the module).
    delta = 1e-3
    #: Leader probability; 1 is plain Thompson sampling.
    leader_prob = 1.0
    max_tries = 1

    # The index steers which draws are made, so a bit-identical resume needs it;
    # the ladder is a pure function of each state, filled lazily, and is left out.
    state_keys = ("_fs", "_ist", "_gs")

    def prepare(self, context):
        super().prepare(context)
        self._fs, self._ist, self._gs, self._ladder = new_state(self.n_arms)

    def _state(self, posterior) -> ThompsonIndex:
        if getattr(self, "_fs", None) is None or self._fs.shape[1] != posterior.n_arms:
            self.reset(posterior.n_arms, getattr(self, "budget", None))
        return ThompsonIndex(self._fs, self._ist, self._gs, self._ladder, float(self.delta),
                             float(self.leader_prob), int(self.max_tries))

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
        ix = self._state(posterior)
        return ts_choose(generator_key(rng), posterior.alpha, posterior.beta, k, -1, ix.fs,
                         ix.ist, ix.gs, ix.ladder, ix.delta, ix.leader_prob, ix.max_tries)

    def fused_state(self, posterior) -> ThompsonIndex:
        """The index a fused planning loop decides with (:mod:`mabgrasp._fused`)."""
        return self._state(posterior)


class ThompsonSampling(_IndexedThompson):
    """Thompson sampling (Thompson 1933; Laskey et al., Algorithm 1).

    Draw ``p_k ~ Beta(alpha_k, beta_k)`` for every arm and pull the argmax. With
    ``k > 1`` (batch Thompson), ``k`` independent draws give ``k`` arms. The
    argmax is found without drawing every arm, with exactly the same law (see
    :mod:`mabgrasp.bandits.thompson_index`).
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
        beta = check_real("beta", beta, 0.0, 1.0, low_open=True, high_open=True)
        max_tries = check_int("max_tries", max_tries, 1)
        self.beta = beta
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

    state_keys = ("_ub", "_rate", "_all_pulled", "_t")

    def __init__(self, delta: float = 0.05, alpha: float = 1.1, k1: float = 405.5,
                 refresh: float = 0.01) -> None:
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


class SequentialHalving(Policy):
    """Sequential halving for a fixed budget (Karnin, Koren & Somekh, ICML 2013).

    ``ceil(log2 K)`` rounds; round ``r`` pulls each of its ``|S_r|`` survivors
    ``floor(T / (|S_r| ceil(log2 K)))`` times (at least once), then keeps the
    better half by sample mean. Within a round the schedule is fixed, so the
    whole round may be pulled as one batch. Pulls after the last round go to
    the survivor. Needs the budget ``T`` (the planner passes ``max_pulls``).
    """

    name = "halving"

    state_keys = ("alive", "_round", "_queue", "_pos", "_rng_state")

    def prepare(self, context):
        super().prepare(context)
        if self.budget is None:
            raise ConfigError("sequential halving needs a pull budget (max_pulls)")
        self.rounds = max(1, math.ceil(math.log2(max(self.n_arms, 2))))
        self.alive = np.ones(self.n_arms, dtype=bool)
        self._round = 0
        self._rng = self._own_rng()
        self._start_round()

    _rng_state = IterativePruning._rng_state

    def _start_round(self):
        idx = np.flatnonzero(self.alive)
        per = max(1, int(self.budget // (idx.size * self.rounds)))
        self._queue = np.repeat(idx[None, :], per, axis=0).ravel()
        self._pos = 0

    def max_batch(self, posterior):
        return max(1, self._queue.size - self._pos)

    def select(self, posterior, rng, k=1):
        k = _check_k(k, posterior.n_arms)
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
    options = ("gamma",)
    # The index array is a pure function of the posterior (table lookups): left
    # out of the state and rebuilt on the next decision.
    state_keys = ()

    def __init__(self, gamma: float = 0.98, table=None, cache_dir=None) -> None:
        self.gamma = check_real("gamma", gamma, 0.0, 1.0, low_open=True, high_open=True)
        self.table = table
        self.cache_dir = cache_dir

    def prepare(self, context):
        super().prepare(context)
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
