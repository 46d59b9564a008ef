"""Precomputed pull outcomes of any reward source, and brute-force P_F from them.

Ground truth for experiments and checks: ``N`` pulls of every arm, kept as a
``(K, N)`` table that planners can replay (:class:`OutcomeTable`), and the
success fraction with its binomial standard error (:class:`BruteForce`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import ConfigError

__all__ = ["BruteForce", "OutcomeTable"]


@dataclass(frozen=True)
class BruteForce:
    """Brute-force P_F estimates.

    Attributes
    ----------
    p_f : (K,) float64
        Success fraction per arm.
    std_err : (K,) float64
        Binomial standard error ``sqrt(p (1 - p) / N)``.
    n_samples : int
    """

    p_f: np.ndarray = field(repr=False)
    std_err: np.ndarray = field(repr=False)
    n_samples: int = 0

    @classmethod
    def from_table(cls, table: OutcomeTable) -> BruteForce:
        n = table.outcomes.shape[1]
        p = table.outcomes.mean(axis=1)
        return cls(p_f=p, std_err=np.sqrt(p * (1 - p) / n), n_samples=n)

    @property
    def best(self) -> int:
        return int(np.argmax(self.p_f))


@dataclass(frozen=True)
class OutcomeTable:
    """A precomputed ``(K, N)`` table of pull outcomes that planners can replay.

    ``pull(arms, pulls)`` returns ``outcomes[k, j mod N]``: pulls past the table
    wrap around, which keeps the Bernoulli rate but repeats samples.

    Attributes
    ----------
    outcomes : (K, N) bool
    """

    outcomes: np.ndarray = field(repr=False)

    @property
    def n_arms(self) -> int:
        return int(self.outcomes.shape[0])

    def pull(self, arms, pulls) -> np.ndarray:
        """Replayed rewards, ``(n,) uint8``."""
        arms = np.asarray(arms, dtype=np.int64)
        pulls = np.asarray(pulls, dtype=np.int64)
        return self.outcomes[arms, pulls % self.outcomes.shape[1]].astype(np.uint8)

    def rewards_ahead(self, arms, starts, width: int):
        """Rewards of pull indices ``starts[i] ... starts[i] + width - 1`` of
        ``arms[i]``: ``(n, width) uint8`` and the valid lengths ``(n,)``."""
        arms = np.asarray(arms, dtype=np.int64).ravel()
        starts = np.asarray(starts, dtype=np.int64).ravel()
        j = (starts[:, None] + np.arange(width)[None, :]) % self.outcomes.shape[1]
        return (
            self.outcomes[arms[:, None], j].astype(np.uint8),
            np.full(arms.size, width, np.int64),
        )

    def p_f(self) -> np.ndarray:
        return self.outcomes.mean(axis=1)

    def misleading(self, top: int = 500) -> OutcomeTable:
        """The paper's worst case (Fig. 6): misleading samples first.

        Each of the ``top`` arms with the highest P_F sees its failures first and
        its successes last; every other arm sees its successes first. Row sums,
        and so every P_F, are unchanged.

        Parameters
        ----------
        top : int
            How many arms count as "top".
        """
        k = self.n_arms
        if not 0 <= top <= k:
            raise ConfigError(f"top must be in [0, {k}], got {top!r}")
        order = np.argsort(-self.p_f(), kind="stable")
        out = np.sort(self.outcomes, axis=1)  # failures first
        bottom = order[top:]
        out[bottom] = out[bottom, ::-1]
        return OutcomeTable(outcomes=out)
