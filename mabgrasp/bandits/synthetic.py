"""Synthetic Bernoulli arms, for tests and policy studies without grasps."""

#: numba cache salt: ecbe316763061735 (tools/numba_salt.py)
from __future__ import annotations

import numba
import numpy as np

from mabgrasp.errors import ConfigError
from mabgrasp.rng import STREAM_SYNTHETIC, hash_counter, seed_key, to_unit


@numba.njit(cache=True)
def _bernoulli(key, means, arms, pulls, out):
    for e in range(arms.shape[0]):
        u = to_unit(hash_counter(key, STREAM_SYNTHETIC, arms[e], pulls[e], 0))
        out[e] = 1 if u < means[arms[e]] else 0


class BernoulliArms:
    """``K`` Bernoulli arms with known means; the reward of (arm k, pull j) is a
    pure function of ``(seed, k, j)``, like the grasp sampler's.

    Parameters
    ----------
    means : (K,) float
        Success probabilities in [0, 1].
    seed : int
    """

    #: Rewards are pure functions of (seed, arm, pull) for any pull index, so
    #: pulls at indices a plan never used are fresh samples (:mod:`mabgrasp.planning.verify`).
    fresh_pulls = True

    def __init__(self, means, seed: int = 0) -> None:
        means = np.asarray(means, dtype=np.float64)
        if means.ndim != 1 or means.size < 1:
            raise ConfigError("means must be a non-empty (K,) array")
        if not np.all((means >= 0) & (means <= 1)):
            raise ConfigError("means must lie in [0, 1]")
        self.means = means
        self.seed = int(seed)
        self._key = seed_key(self.seed)

    @property
    def n_arms(self) -> int:
        return int(self.means.size)

    def pull(self, arms, pulls) -> np.ndarray:
        """Rewards, ``(n,) uint8``."""
        arms = np.ascontiguousarray(arms, dtype=np.int64).ravel()
        pulls = np.ascontiguousarray(pulls, dtype=np.int64).ravel()
        out = np.empty(arms.size, dtype=np.uint8)
        _bernoulli(self._key, self.means, arms, pulls, out)
        return out

    def rewards_ahead(self, arms, starts, width: int):
        """Rewards of pull indices ``starts[i] ... starts[i] + width - 1`` of
        ``arms[i]``: ``(n, width) uint8`` and the valid lengths ``(n,)``."""
        arms = np.asarray(arms, dtype=np.int64).ravel()
        starts = np.asarray(starts, dtype=np.int64).ravel()
        a = np.repeat(arms, width)
        j = (starts[:, None] + np.arange(width)[None, :]).ravel()
        return self.pull(a, j).reshape(arms.size, width), np.full(arms.size, width, np.int64)
