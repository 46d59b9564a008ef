"""The one Python decision loop: batch size, step, pull, learn, timed.

The serial planner (:class:`~mabgrasp.planning.planner.Planner`), the split
scheme's arm subsets (:class:`~mabgrasp.distributed.subset.SubsetActor`) and
the batch scheme's rounds (:class:`~mabgrasp.distributed.batch.BatchScheme`)
all decide, pull and learn through a :class:`Stepper`, so there is one order of
operations (:mod:`mabgrasp.bandits.step`) and one account of where the time
goes. Where the policy and the source allow it, :meth:`Stepper.advance` runs a
stretch of the fused numba loop (:class:`~mabgrasp.planning.fused.FusedLoop`)
instead of one Python decision.
"""

from __future__ import annotations

import time

import numpy as np

from mabgrasp.bandits.fused_form import FusedPolicy
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.bandits.step import apply, batch_size, step
from mabgrasp.planning.fused import FusedLoop, fused_mode
from mabgrasp.rng import generator_key

__all__ = ["Stepper"]


class Stepper:
    """Decisions of one policy on one posterior, counted and timed.

    Parameters
    ----------
    policy : Policy
        Prepared.
    posterior : BetaPosterior
        Updated in place.
    counts : (K,) int64
        Pulls so far per arm (updated in place): arm ``k``'s next pull index.
    rng : numpy.random.Generator or None
        The decision stream (a caller working in rounds sets :attr:`rng` for each).
    width : int, optional
        Arms per decision of a parallel scheme (:func:`~mabgrasp.bandits.step.batch_size`).
    source : reward source, optional
        Where :meth:`advance` pulls.
    fused : bool
        Let :meth:`advance` use the fused loop when ``source`` and ``policy``
        allow it (:func:`~mabgrasp.planning.fused.fused_mode`).
    cache_width : int
        Rewards cached ahead per arm on the fused cached path.

    Attributes
    ----------
    decide_s, sample_s : float
        Seconds deciding and learning, and pulling (on the fused paths: in the
        numba loop, rewards evaluated there included, and in Python).
    decisions : int
        Python decisions plus fused pulls.
    mode : str or None
        The fused loop's mode, or None (every pull in Python).
    """

    def __init__(
        self,
        policy: Policy,
        posterior: BetaPosterior,
        counts: np.ndarray,
        rng: np.random.Generator | None,
        *,
        width: int | None = None,
        source=None,
        fused: bool = False,
        cache_width: int = 64,
    ) -> None:
        self.posterior = posterior
        self.counts = counts
        self.rng = rng
        self.width = width
        self.source = source
        self.cache_width = int(cache_width)
        self._allow_fused = bool(fused)
        self.policy = policy
        self.decide_s = 0.0
        self.sample_s = 0.0
        self.decisions = 0

    @property
    def policy(self) -> Policy:
        """The policy deciding (assignable: the fused loop then starts afresh)."""
        return self._policy

    @policy.setter
    def policy(self, policy: Policy) -> None:
        self._policy = policy
        fused = self._allow_fused and self.source is not None
        self.mode = fused_mode(self.source, policy) if fused else None
        self._loop: FusedLoop | None = None

    def _stream(self) -> np.random.Generator:
        if self.rng is None:
            raise RuntimeError("the stepper has no decision stream: set its rng first")
        return self.rng

    def choose(self, room: int) -> tuple[np.ndarray, np.ndarray]:
        """One decision of up to ``room`` pulls, numbered (timed as deciding).

        Returns
        -------
        arms, pulls : (k,) int64
        """
        t0 = time.perf_counter()
        k = batch_size(self.policy, self.posterior, room, self.width)
        arms, j = step(self.policy, self.posterior, self.counts, self._stream(), k)
        self.decisions += 1
        self.decide_s += time.perf_counter() - t0
        return arms, j

    def learn(self, arms: np.ndarray, rewards: np.ndarray) -> None:
        """Count the rewards of ``arms`` in the posterior and the policy (timed as deciding)."""
        t0 = time.perf_counter()
        apply(self.policy, self.posterior, arms, rewards)
        self.decide_s += time.perf_counter() - t0

    def pull(self, arms: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Pull ``arms`` at pull indices ``j`` from the source (timed as
        sampling) and learn their rewards.

        Returns
        -------
        (k,) rewards
        """
        t0 = time.perf_counter()
        rewards = self.source.pull(arms, j)
        self.sample_s += time.perf_counter() - t0
        self.learn(arms, rewards)
        return rewards

    def advance(self, room: int) -> tuple[np.ndarray, np.ndarray]:
        """Up to ``room`` pulls: a fused stretch, or one Python decision.

        Returns
        -------
        arms : (n,) int64
            The arms pulled (on the fused path a view of a buffer that the
            next call reuses).
        rewards : (n,)
        """
        if self.mode is None:
            arms, j = self.choose(room)
            return arms, self.pull(arms, j)
        if self._loop is None:
            policy = self.policy
            assert isinstance(policy, FusedPolicy)  # fused_mode said so
            self._loop = FusedLoop(self.source, policy, self.mode, self.cache_width)
        arms, rewards, t_dec, t_smp = self._loop.run(
            generator_key(self._stream()), self.posterior, self.counts, room
        )
        self.decide_s += t_dec
        self.sample_s += t_smp
        self.decisions += int(arms.size)
        return arms, rewards
