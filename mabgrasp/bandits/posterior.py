"""Beta posteriors of a Bernoulli bandit, held as two ``(K,)`` arrays."""

#: numba cache salt: 16c462b564fb2851 (tools/numba_salt.py)
from __future__ import annotations

import numba
import numpy as np

from mabgrasp.bandits._beta import beta_interval
from mabgrasp.errors import ConfigError, check_int, check_positive


@numba.njit(cache=True)
def _top_ties(values):
    """Index of the first maximum and how many entries tie with it (NaN ignored)."""
    best = -np.inf
    first = -1
    ties = 0
    for i in range(values.shape[0]):
        v = values[i]
        if v > best:
            best = v
            first = i
            ties = 1
        elif v == best:
            if first < 0:
                first = i
            ties += 1
    return first, ties


@numba.njit(cache=True)
def _nth_top(values, r):
    """Index of the ``r``-th entry (from 0) equal to the maximum."""
    best = -np.inf
    for i in range(values.shape[0]):
        if values[i] > best:
            best = values[i]
    for i in range(values.shape[0]):
        if values[i] == best:
            if r == 0:
                return i
            r -= 1
    return -1


@numba.njit(inline="always", cache=True)
def add_reward(alpha, beta, arm, r):
    """Count reward ``r`` (0 or 1) of ``arm`` in the posterior ``alpha, beta``
    ((K,) float64, updated): the one posterior update, of
    :meth:`BetaPosterior.update` and of the fused planning loops alike."""
    alpha[arm] += r
    beta[arm] += 1.0 - r


@numba.njit(cache=True)
def _add_one(alpha, beta, arm, r):
    add_reward(alpha, beta, arm, r)


@numba.njit(cache=True)
def _add_counts(alpha, beta, arms, rewards):
    # One pass, any batch size (np.add.at costs milliseconds for 20,000 pulls).
    for i in range(arms.shape[0]):
        add_reward(alpha, beta, arms[i], rewards[i])


def argmax_random_tie(values: np.ndarray, rng: np.random.Generator, k: int = 1) -> np.ndarray:
    """Indices of the ``k`` largest entries, ties broken uniformly at random.

    This is the one tie-break helper every policy and the best-arm estimate use.
    Ties matter: at the start all arms share the Beta(1, 1) prior, and a fixed
    tie order would always favour arm 0.

    Parameters
    ----------
    values : (K,) float
        Scores; larger is better. ``-inf`` marks arms that must not be chosen.
    rng : numpy.random.Generator
        Source of the tie-breaking noise.
    k : int
        How many indices to return (``1 <= k <= K``).

    Returns
    -------
    (k,) int64
        Distinct arm indices, best first.
    """
    values = np.ascontiguousarray(values, dtype=np.float64)
    n = values.shape[0]
    if not 1 <= k <= n:
        raise ConfigError(f"k must be in [1, {n}], got {k}")
    if k == 1:
        first, ties = _top_ties(values)
        if first < 0:  # all NaN
            first, ties = 0, n
            values = np.zeros(n)
        if ties == 1:
            return np.array([first], dtype=np.int64)
        return np.array([_nth_top(values, int(rng.integers(0, ties)))], dtype=np.int64)
    # After a random permutation every rule that looks only at positions picks
    # among tied entries uniformly: a partial selection, then a stable sort of
    # the k chosen (O(n), not a full sort of 20,000 values).
    perm = rng.permutation(n)
    v = -values[perm]
    top = np.argpartition(v, k - 1)[:k] if k < n else np.arange(n)
    order = top[np.argsort(v[top], kind="stable")]
    return perm[order].astype(np.int64)


class BetaPosterior:
    """Independent Beta posteriors over ``K`` Bernoulli arms.

    Parameters
    ----------
    n_arms : int
        Number of arms ``K >= 1``.
    alpha0, beta0 : float
        Prior pseudo-counts (the paper uses Beta(1, 1)).

    Attributes
    ----------
    alpha, beta : (K,) float64
        Posterior parameters: prior plus successes and failures.
    """

    def __init__(self, n_arms: int, alpha0: float = 1.0, beta0: float = 1.0) -> None:
        n_arms = check_int("n_arms", n_arms, 1)
        check_positive("alpha0", alpha0)
        check_positive("beta0", beta0)
        self.alpha0 = float(alpha0)
        self.beta0 = float(beta0)
        self.alpha = np.full(int(n_arms), self.alpha0)
        self.beta = np.full(int(n_arms), self.beta0)

    @classmethod
    def from_arrays(
        cls, alpha: np.ndarray, beta: np.ndarray, alpha0: float = 1.0, beta0: float = 1.0
    ) -> BetaPosterior:
        """Build a posterior from existing ``(K,)`` parameter arrays (copied)."""
        alpha = np.asarray(alpha, dtype=np.float64)
        beta = np.asarray(beta, dtype=np.float64)
        if alpha.shape != beta.shape or alpha.ndim != 1:
            raise ConfigError("alpha and beta must be (K,) arrays of one shape")
        post = cls(alpha.shape[0], alpha0, beta0)
        post.alpha[:] = alpha
        post.beta[:] = beta
        return post

    @property
    def n_arms(self) -> int:
        return self.alpha.shape[0]

    def update(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        """Add a batch of observations.

        Parameters
        ----------
        arms : (n,) int
            Arm indices; repeats are allowed and all counted.
        rewards : (n,) bool or {0, 1}
            Observed rewards.
        """
        if len(arms) == 1 and len(rewards) == 1:
            k, r1 = int(arms[0]), float(rewards[0])
            if not 0 <= k < self.alpha.shape[0]:
                raise ConfigError(f"arm indices must be in [0, {self.n_arms})")
            _add_one(self.alpha, self.beta, k, r1)
            return
        arms = np.ascontiguousarray(arms, dtype=np.int64).ravel()
        r = np.ascontiguousarray(rewards, dtype=np.float64).ravel()
        if arms.shape != r.shape:
            raise ConfigError("arms and rewards must have the same length")
        if arms.size and (arms.min() < 0 or arms.max() >= self.n_arms):
            raise ConfigError(f"arm indices must be in [0, {self.n_arms})")
        _add_counts(self.alpha, self.beta, arms, r)

    @property
    def pulls(self) -> np.ndarray:
        """(K,) float: observations per arm, ``alpha + beta - alpha0 - beta0``."""
        return self.alpha + self.beta - self.alpha0 - self.beta0

    @property
    def total_pulls(self) -> int:
        return int(round(float(self.pulls.sum())))

    def _params(self, arms):
        if arms is None:
            return self.alpha, self.beta
        return self.alpha[arms], self.beta[arms]

    def mean(self, arms: np.ndarray | int | None = None):
        """Posterior means ``alpha / (alpha + beta)`` (the paper's Eq. 1).

        Parameters
        ----------
        arms : (m,) int, int or None
            Which arms; all ``K`` when None (one arm costs O(1), not O(K)).

        Returns
        -------
        (m,) float or float
        """
        a, b = self._params(arms)
        return a / (a + b)

    def sample_mean(self, arms: np.ndarray | int | None = None):
        """Empirical success rates; 0.5 for arms never pulled.

        Parameters
        ----------
        arms : (m,) int, int or None
            Which arms; all ``K`` when None.

        Returns
        -------
        (m,) float or float
        """
        a, b = self._params(arms)
        n = a + b - self.alpha0 - self.beta0
        succ = a - self.alpha0
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, succ / np.maximum(n, 1e-300), 0.5)

    def interval(self, arms: np.ndarray | int | None = None, level: float = 0.95):
        """Equal-tailed credible interval from Beta quantiles.

        Parameters
        ----------
        arms : (m,) int, int or None
            Which arms; all when None.
        level : float
            Credible level in (0, 1).

        Returns
        -------
        low, high : (m,) float or float
        """
        if not 0.0 < level < 1.0:
            raise ConfigError(f"level must be in (0, 1), got {level!r}")
        a, b = self._params(arms)
        tail = 0.5 * (1.0 - level)
        if np.ndim(a) == 0:
            lo, hi = beta_interval(
                np.array([a], dtype=np.float64), np.array([b], dtype=np.float64), tail
            )
            return float(lo[0]), float(hi[0])
        return beta_interval(
            np.ascontiguousarray(a, dtype=np.float64),
            np.ascontiguousarray(b, dtype=np.float64),
            tail,
        )

    def best(self, rng: np.random.Generator) -> int:
        """The best-arm estimate: highest posterior mean, ties broken at random."""
        return int(argmax_random_tie(self.mean(), rng)[0])

    def copy(self) -> BetaPosterior:
        return BetaPosterior.from_arrays(self.alpha, self.beta, self.alpha0, self.beta0)
