"""The reward sampler: ``pull(arms, pulls) -> rewards`` for one object.

A pull of arm ``k`` evaluates force closure (Laskey et al., Eq. 2-3) on one fresh
sample of shape (from the GPIS), pose, approach and friction. The sample for the
``j``-th pull of arm ``k`` is a pure function of ``(seed, k, j)``.

With common random numbers (the default) the ``j``-th pull of every arm uses the
``j``-th shape and pose sample; each arm's rewards stay i.i.d. Bernoulli(P_F),
and one sampled SDF grid serves every arm's ``j``-th pull. Independent sampling
(``crn=False``) draws a fresh shape and pose for every (arm, pull).
"""

from __future__ import annotations

import numpy as np

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.models.contract import check_pulls
from mabgrasp.models.outcomes import BruteForce, OutcomeTable
from mabgrasp.planar.quality.reward import (
    LiveInputs,
    RewardKernel,
    evaluate_batch,
    pack_reward_kernel,
)
from mabgrasp.rng import STREAM_SHAPE, STREAM_SHAPE_INDEPENDENT, normals_block, seed_key

#: Shape samples generated together when the cache misses.
_BLOCK = 32


class RewardSampler:
    """Reproducible Monte-Carlo force-closure rewards for one grasp problem.

    Parameters
    ----------
    problem : mabgrasp.planar.problem.GraspProblem
    seed : int
        Seed of every draw.
    crn : bool
        Common random numbers across arms (see module docstring).
    max_cached_shapes : int
        How many sampled SDF grids (float32) to keep for pull indices from 0.
        Grids beyond are sampled a block at a time, and the last few blocks are
        kept (a leader pulled thousands of times asks for j, j + 1, ... next).
    """

    #: Rewards are pure functions of (seed, arm, pull) for any pull index, so
    #: pulls at indices a plan never used are fresh samples (:mod:`mabgrasp.planning.verify`).
    fresh_pulls = True

    #: Blocks of grids kept for pull indices beyond ``max_cached_shapes``.
    far_blocks = 4

    def __init__(
        self, problem, seed: int = 0, *, crn: bool = True, max_cached_shapes: int = 8192
    ) -> None:
        if max_cached_shapes < 0:
            raise ConfigError(f"max_cached_shapes must be >= 0, got {max_cached_shapes!r}")
        self.problem = problem
        self.seed = int(seed)
        self.crn = bool(crn)
        self.max_cached_shapes = int(max_cached_shapes)
        self._key = seed_key(self.seed)
        #: The reward kernel's inputs (:class:`~mabgrasp.planar.quality.reward.RewardKernel`).
        self.kernel: RewardKernel = pack_reward_kernel(problem, self._key, self.crn)
        self._reset_cache()

    def _reset_cache(self) -> None:
        m = self.problem.grid_size
        self._cache = np.empty((0, m, m), dtype=np.float32)
        self._have = np.zeros(0, dtype=bool)
        self._far: dict = {}

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("_cache", "_have", "_far"):
            state.pop(k)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._reset_cache()

    @property
    def n_arms(self) -> int:
        return len(self.problem.candidates)

    def shape_samples(self, ids: np.ndarray, *, independent_arms: np.ndarray | None = None):
        """Sampled SDF grids.

        Parameters
        ----------
        ids : (B,) int
            Shape-sample indices (the pull index ``j`` under CRN).
        independent_arms : (B,) int, optional
            With independent sampling, the arm of each sample.

        Returns
        -------
        (B, M, M) float64
        """
        ids = np.asarray(ids, dtype=np.int64)
        mm = self.problem.grid_size ** 2
        if independent_arms is None:
            z = normals_block(self._key, STREAM_SHAPE, ids, 0, mm)
            return self.problem.gpis.sample(z)
        arms = np.asarray(independent_arms, dtype=np.int64)
        out = np.empty((ids.shape[0], mm))
        for b in range(ids.shape[0]):
            out[b] = normals_block(
                self._key, STREAM_SHAPE_INDEPENDENT, arms[b : b + 1], int(ids[b]), mm
            )[0]
        return self.problem.gpis.sample(out)

    def _ensure_cached(self, need: np.ndarray) -> None:
        """Make sure the grids of pull indices ``need`` (all below the cap) are cached."""
        top = int(need.max()) + 1
        if top <= self._have.shape[0] and self._have[need].all():
            return
        if top > self._have.shape[0]:
            size = -(-top // _BLOCK) * _BLOCK
            new = min(self.max_cached_shapes, max(size, 2 * self._have.shape[0]))
            grown = np.empty((new,) + self._cache.shape[1:], dtype=np.float32)
            grown[: self._cache.shape[0]] = self._cache
            have = np.zeros(new, dtype=bool)
            have[: self._have.shape[0]] = self._have
            self._cache, self._have = grown, have
        missing = need[~self._have[need]]
        if missing.size:
            # Whole aligned blocks: one GEMM per block costs far less than one
            # GEMV per grid, and sequential policies ask for j, j+1, ... next.
            blocks = np.unique(missing // _BLOCK)
            todo = (blocks[:, None] * _BLOCK + np.arange(_BLOCK)[None, :]).ravel()
            todo = todo[todo < self._have.shape[0]]
            todo = todo[~self._have[todo]]
            self._cache[todo] = self.shape_samples(todo)
            self._have[todo] = True

    def _grids_for(self, j_unique: np.ndarray) -> np.ndarray:
        """Grids for sorted unique pull indices, through the cache."""
        cap = self.max_cached_shapes
        inside = j_unique < cap
        need_cache = j_unique[inside]
        if need_cache.size:
            self._ensure_cached(need_cache)
        grids = np.empty((j_unique.shape[0],) + self._cache.shape[1:], dtype=np.float32)
        grids[inside] = self._cache[j_unique[inside]]
        for i in np.flatnonzero(~inside):
            grids[i] = self._far_grid(int(j_unique[i]))
        return grids

    def _far_grid(self, j: int) -> np.ndarray:
        """Grid of pull index ``j`` beyond the cache, through the recent blocks."""
        b = j // _BLOCK
        block = self._far.pop(b, None)
        if block is None:
            block = self.shape_samples(b * _BLOCK + np.arange(_BLOCK)).astype(np.float32)
            if len(self._far) >= self.far_blocks:
                self._far.pop(next(iter(self._far)))
        self._far[b] = block  # most recently used last
        return block[j - b * _BLOCK]

    def pull(self, arms, pulls) -> np.ndarray:
        """Rewards of the given (arm, pull index) pairs.

        Parameters
        ----------
        arms : (n,) int
            Arm indices in ``[0, K)``.
        pulls : (n,) int
            Pull indices ``j >= 0`` (the j-th pull of that arm).

        Returns
        -------
        (n,) uint8
            1 where force closure held on that sample.
        """
        arms, pulls, j_hi = check_pulls(arms, pulls, self.n_arms)
        if arms.size == 0:
            return np.zeros(0, dtype=np.uint8)
        out = np.empty(arms.size, dtype=np.uint8)
        if self.crn and j_hi < self.max_cached_shapes:
            # Evaluate straight from the cache: slot of pull j is j.
            if arms.size > 1 or j_hi >= self._have.shape[0] or not self._have[j_hi]:
                self._ensure_cached(pulls)
            grids, slots = self._cache, pulls
        elif self.crn:
            j_unique, slots = np.unique(pulls, return_inverse=True)
            grids = self._grids_for(j_unique)
        else:
            grids = self.shape_samples(pulls, independent_arms=arms).astype(np.float32)
            slots = np.arange(arms.size, dtype=np.int64)
        evaluate_batch(grids, np.ascontiguousarray(slots, dtype=np.int64), arms, pulls,
                       self.kernel, out)
        return out

    @property
    def shape_block(self) -> int:
        """Pull indices whose shape grids are sampled together (aligned blocks of
        this many, one GEMM each): work split by pull index should cut at its
        multiples, or both sides pay for the block they share. 1 without common
        random numbers (every pull has its own sample)."""
        return _BLOCK if self.crn else 1

    def live_grids(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The cached shape grids, to evaluate rewards inside numba with
        :attr:`kernel`: ``(grids, have)``, ``(S, M, M) float32`` and ``(S,)
        bool`` (which are sampled); None without common random numbers (every
        pull then has a shape sample of its own). They are the live cache:
        call again after a pull that may have grown it."""
        if not self.crn:
            return None
        return self._cache, self._have

    def live_rewards(self) -> LiveInputs | None:
        """The live fused loop's inputs (:class:`~mabgrasp.models.contract.LiveRewards`):
        :meth:`live_grids` and :attr:`kernel`, or None without common random numbers."""
        live = self.live_grids()
        return None if live is None else LiveInputs(live[0], live[1], self.kernel)

    def brute_force(self, n_samples: int, *, arms=None, start: int = 0, chunk: int = 64):
        """Monte-Carlo P_F of every arm from ``n_samples`` pulls each.

        Parameters
        ----------
        n_samples : int
            Pulls per arm, indices ``start .. start + n_samples - 1``.
        arms : (m,) int, optional
            Subset of arms (default all).
        start : int
            First pull index; use a different one from the planner's to get an
            estimate independent of what the planner saw.
        chunk : int
            Pull indices per batch.

        Returns
        -------
        BruteForce
        """
        table = self.outcome_table(n_samples, arms=arms, start=start, chunk=chunk)
        return BruteForce.from_table(table)

    def outcome_table(self, n_samples: int, *, arms=None, start: int = 0, chunk: int = 64):
        """The ``(m, N)`` boolean table of outcomes of pulls ``start .. start+N-1``.

        Returns
        -------
        OutcomeTable
        """
        n_samples = check_int("n_samples", n_samples, 1)
        arms = np.arange(self.n_arms) if arms is None else np.asarray(arms, dtype=np.int64)
        n = n_samples
        out = np.empty((arms.size, n), dtype=bool)
        for j0 in range(0, n, chunk):
            js = np.arange(j0, min(n, j0 + chunk)) + start
            aa = np.repeat(arms, js.size)
            jj = np.tile(js, arms.size)
            out[:, j0 : j0 + js.size] = self.pull(aa, jj).reshape(arms.size, js.size) > 0
        return OutcomeTable(outcomes=out)
