"""Bandit policies: which grasp to sample next.

This module holds the protocol (:class:`Policy`) and the paper's schedule-based
and index policies (uniform allocation, iterative pruning, sequential halving,
Gittins); Thompson sampling is in :mod:`mabgrasp.bandits.thompson`, Bayes-UCB
and KL-LUCB in :mod:`mabgrasp.bandits.best_arm`.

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

import abc
import math

import numpy as np

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.posterior import BetaPosterior, argmax_random_tie
from mabgrasp.errors import ConfigError, check_int, check_real
from mabgrasp.rng import TAG_POLICY_OWN, generator

_UNBOUNDED = 1 << 62


class Policy:
    """Base class; see the module docstring for the protocol."""

    name = "policy"
    #: Run-state attribute names that :meth:`state_dict` carries.
    state_keys: tuple[str, ...] = ()
    #: Constructor parameters whose default a plan's configuration gives, as
    #: ``(parameter, "section.key")`` pairs (pruning's period and fraction come
    #: from the protocol's ``[experiment]``); a ``[policy.params]`` value wins.
    #: Read by :func:`mabgrasp.config.build.policy_kwargs`. Every other
    #: parameter is the constructor's own, bound by name
    #: (:func:`mabgrasp.bandits.registry.check_policy_params`).
    config_defaults: tuple[tuple[str, str], ...] = ()
    #: Constructor parameters that change no decision (where a disk cache
    #: lives): left out of every cache key
    #: (:func:`mabgrasp.bandits.registry.policy_params`).
    key_exempt: tuple[str, ...] = ()

    def notice(self) -> str | None:
        """A one-line warning to show before a run when preparing it will take
        long (a table to build); None (the default) when it will not."""
        return None

    def warm(self) -> None:
        """Build or load what :meth:`prepare` needs from disk caches, so processes
        started later find it ready (default: nothing to do)."""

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
            raise ConfigError(
                f"{self.name} state: missing {sorted(missing)}, unexpected {sorted(extra)}"
            )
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


class SplitsArms(abc.ABC):
    """A policy that draws the split scheme's arm subsets itself (the correlated
    policies keep kernel neighbours together); other policies' subsets are
    uniformly random (:func:`mabgrasp.distributed.split.draw_subsets`)."""

    @abc.abstractmethod
    def split_arms(self, m: int, rng: np.random.Generator) -> list:
        """``m`` disjoint subsets of the prepared problem's arms, drawn from ``rng``.

        Returns
        -------
        list of (n_s,) int arrays
        """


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
    config_defaults = (
        ("period", "experiment.prune_period"),
        ("fraction", "experiment.prune_fraction"),
    )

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
            take = np.concatenate(
                [
                    take,
                    np.repeat(
                        take[-1:] if take.size else np.flatnonzero(self.alive)[:1], k - take.size
                    ),
                ]
            )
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
    key_exempt = ("cache_dir",)
    # The index array is a pure function of the posterior (table lookups): left
    # out of the state and rebuilt on the next decision.
    state_keys = ()

    def __init__(self, gamma: float = 0.98, table=None, cache_dir=None) -> None:
        self.gamma = check_real("gamma", gamma, 0.0, 1.0, low_open=True, high_open=True)
        self.table = table
        self.cache_dir = cache_dir

    def notice(self) -> str | None:
        """Says when the table for ``gamma`` is not cached and takes long to build."""
        if self.table is not None:
            return None
        from mabgrasp.bandits.gittins.cache import build_notice

        return build_notice(self.gamma, None, self.cache_dir)

    def warm(self) -> None:
        """Load (or build and cache) the table for ``gamma``."""
        if self.table is None:
            from mabgrasp.bandits.gittins.cache import load_table

            self.table = load_table(self.gamma, cache_dir=self.cache_dir)

    def prepare(self, context):
        super().prepare(context)
        self.warm()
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
            self._index[k] = self.table.index_one(
                float(posterior.alpha[k]), float(posterior.beta[k])
            )
            return
        u = np.unique(arms)
        self._index[u] = self.table.index(posterior.alpha[u], posterior.beta[u])
