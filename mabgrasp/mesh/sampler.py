"""The 3D reward source: ``pull(arms, pulls) -> rewards`` for one mesh.

A pull of arm ``k`` is one sample of shape, object pose, gripper pose and
friction (:mod:`mabgrasp.mesh.kernel`), a pure function of ``(seed, k, j)``.
With common random numbers (the default) the ``j``-th pull of every arm uses
the ``j``-th shape sample and object pose, so one perturbation grid serves every
arm's ``j``-th pull; each arm's rewards stay i.i.d. Bernoulli(P_F). Shape
samples are drawn a block of pull indices at a time (one set of matrix products
per block) from the normals of ``(seed, STREAM_SHAPE, j, 0, n)``, and the most
recently used blocks are kept up to a memory cap.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from mabgrasp.mesh.kernel import MeshKernel, evaluate_batch, simulate_batch
from mabgrasp.models.contract import check_pulls
from mabgrasp.rng import STREAM_SHAPE, STREAM_SHAPE_INDEPENDENT, normals_block, seed_key

__all__ = ["MeshRewardSampler"]

#: Pull indices whose shape samples are drawn together.
BLOCK = 32


class MeshRewardSampler:
    """Reproducible force-closure rewards of a mesh model's candidates.

    Parameters
    ----------
    model : MeshGraspModel
    seed : int
        Seed of every draw.
    crn : bool
        Common random numbers across arms.
    cache_bytes : int
        Memory for cached shape samples (float32 perturbation grids).
    """

    #: Rewards are pure functions of (seed, arm, pull) for any pull index.
    fresh_pulls = True

    def __init__(
        self, model, seed: int = 0, *, crn: bool = True, cache_bytes: int = 512 * 2**20
    ) -> None:
        #: The grasp model (the contract names a source's model ``problem``).
        self.problem = model
        self.seed = int(seed)
        self.crn = bool(crn)
        self._key = seed_key(self.seed)
        self.kernel: MeshKernel = model.pack_kernel(self._key, self.crn)
        self._field = model.shape_field
        if self._field is None:
            self._none = np.zeros((1, 2, 2, 2), np.float32)
            self._max_blocks = 0
        else:
            per_block = BLOCK * 4 * self._field.size
            self._max_blocks = max(2, int(cache_bytes) // per_block)
        self._blocks: OrderedDict[int, np.ndarray] = OrderedDict()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_blocks"] = OrderedDict()
        return state

    @property
    def n_arms(self) -> int:
        return self.problem.n_arms

    @property
    def shape_block(self) -> int:
        """Pull indices whose shapes are sampled together (1 without CRN)."""
        return BLOCK if self.crn and self._field is not None else 1

    def shape_samples(self, ids: np.ndarray) -> np.ndarray:
        """Perturbation grids of shape-sample indices ``ids`` ((B,) int) ->
        (B, n_1, n_2, n_3) float32 (m)."""
        z = normals_block(self._key, STREAM_SHAPE, np.asarray(ids, np.int64), 0, self._field.size)
        return self._field.sample(z)

    def _block(self, b: int) -> np.ndarray:
        blk = self._blocks.pop(b, None)
        if blk is None:
            blk = self.shape_samples(b * BLOCK + np.arange(BLOCK))
            while len(self._blocks) >= self._max_blocks:
                self._blocks.popitem(last=False)
        self._blocks[b] = blk  # most recently used last
        return blk

    def _deltas(self, arms: np.ndarray, pulls: np.ndarray):
        """The perturbation grids and each entry's slot among them."""
        if self._field is None:
            return self._none, np.zeros(arms.size, np.int64)
        if not self.crn:
            out = np.empty((arms.size, *self._field.shape), np.float32)
            for e in range(arms.size):
                z = normals_block(
                    self._key,
                    STREAM_SHAPE_INDEPENDENT,
                    arms[e : e + 1],
                    int(pulls[e]),
                    self._field.size,
                )
                out[e] = self._field.sample(z)[0]
            return out, np.arange(arms.size, dtype=np.int64)
        if pulls.size == 1:
            j = int(pulls[0])
            return self._block(j // BLOCK), np.array([j % BLOCK], np.int64)
        blocks, inv = np.unique(pulls // BLOCK, return_inverse=True)
        grids = np.concatenate([self._block(int(b)) for b in blocks])
        return grids, inv.astype(np.int64) * BLOCK + pulls % BLOCK

    def pull(self, arms, pulls) -> np.ndarray:
        """Rewards of the given (arm, pull index) pairs.

        Parameters
        ----------
        arms : (n,) int
            Arm indices in ``[0, K)``.
        pulls : (n,) int
            Pull indices ``j >= 0``.

        Returns
        -------
        (n,) float64
            1.0 where force closure held on that sample, else 0.0.
        """
        arms, pulls = check_pulls(arms, pulls, self.n_arms)[:2]
        out = np.empty(arms.size, dtype=np.float64)
        if arms.size:
            grids, slots = self._deltas(arms, pulls)
            evaluate_batch(grids, slots, arms, pulls, self.kernel, out)
        return out

    def simulate(self, arms, pulls):
        """Jaw closing of each (arm, pull) without the closure test: status
        codes, contacts and normals in the object frame, and friction (see
        :func:`mabgrasp.mesh.kernel.simulate_batch`)."""
        arms, pulls = check_pulls(arms, pulls, self.n_arms)[:2]
        grids, slots = self._deltas(arms, pulls)
        return simulate_batch(grids, slots, arms, pulls, self.kernel)

    def brute_force(self, n_samples: int, *, start: int = 0, chunk: int = 64) -> np.ndarray:
        """Monte-Carlo P_F of every arm from pulls ``start .. start + n_samples - 1``.

        Returns
        -------
        (K,) float64
        """
        k = self.n_arms
        total = np.zeros(k)
        arms_all = np.arange(k, dtype=np.int64)
        for j0 in range(start, start + n_samples, chunk):
            js = np.arange(j0, min(j0 + chunk, start + n_samples), dtype=np.int64)
            arms = np.repeat(arms_all, js.size)
            pulls = np.tile(js, k)
            total += self.pull(arms, pulls).reshape(k, js.size).sum(axis=1)
        return total / n_samples
