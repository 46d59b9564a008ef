"""What a policy is told about the problem before a run (``Policy.prepare``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.rng import check_seed


@dataclass(frozen=True)
class PolicyContext:
    """The problem as a policy sees it at the start of a run.

    Parameters
    ----------
    n_arms : int
        ``K >= 1``.
    budget : int, optional
        Pull budget ``T_s`` (sequential halving needs it; Bayes-UCB uses it).
    centers : (K, 2) float64, optional
        Grasp-axis centres in cells, when the arms are grasps (for policies that
        share evidence between nearby grasps).
    angles : (K,) float64, optional
        Grasp-axis angles in rad, in [0, π).
    seed : int
        Seeds the policy's own streams (draws it makes outside ``select``).
    origin : (2,) float64, optional
        Reference point of line kernels (cells): the whole problem's mean
        centre when these arms are a subset of it, so a subset's kernel is the
        whole problem's (:class:`~mabgrasp.bandits.similarity.GraspFeatures`);
        None: these centres' mean.
    embedding : (K, D) float64, optional
        3D grasps embedded for the correlated kernel
        (:func:`~mabgrasp.bandits.embedding.grasp_embedding`), when the arms are
        3D grasps; the kernel is ``exp(-|e_i - e_j|^2 / 2)``.
    """

    n_arms: int
    budget: int | None = None
    centers: np.ndarray | None = field(default=None, repr=False)
    angles: np.ndarray | None = field(default=None, repr=False)
    seed: int = 0
    origin: np.ndarray | None = field(default=None, repr=False)
    embedding: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_arms", check_int("n_arms", self.n_arms, 1))
        if self.budget is not None:
            object.__setattr__(self, "budget", check_int("budget", self.budget, 1))
        object.__setattr__(self, "seed", check_seed(self.seed))
        k = self.n_arms
        if self.centers is not None and np.shape(self.centers) != (k, 2):
            raise ConfigError(f"centers must have shape ({k}, 2), got {np.shape(self.centers)}")
        if self.angles is not None and np.shape(self.angles) != (k,):
            raise ConfigError(f"angles must have shape ({k},), got {np.shape(self.angles)}")
        if self.origin is not None and np.shape(self.origin) != (2,):
            raise ConfigError(f"origin must have shape (2,), got {np.shape(self.origin)}")
        if self.embedding is not None and (
            np.ndim(self.embedding) != 2 or np.shape(self.embedding)[0] != k
        ):
            raise ConfigError(f"embedding must have shape ({k}, D), got {np.shape(self.embedding)}")

    def subset(self, arms, budget: int | None = None) -> PolicyContext:
        """The context of ``arms`` alone (a split-scheme subset), ``budget`` its own.

        Its grasp features are these arms' and its ``origin`` stays this
        context's (its own, else its centres' mean), so a line kernel over the
        subset is this context's restricted to it.
        """
        arms = np.asarray(arms, dtype=np.int64)
        if self.embedding is not None:
            return PolicyContext(arms.size, budget, seed=self.seed, embedding=self.embedding[arms])
        if self.centers is None or self.angles is None:
            return PolicyContext(arms.size, budget, seed=self.seed)
        origin = self.centers.mean(axis=0) if self.origin is None else self.origin
        return PolicyContext(
            arms.size,
            budget,
            centers=self.centers[arms],
            angles=self.angles[arms],
            seed=self.seed,
            origin=origin,
        )

    @classmethod
    def for_source(cls, source, budget: int | None = None, seed: int = 0) -> PolicyContext:
        """The context of a reward source: grasp features when it has a planar
        grasp model (:func:`~mabgrasp.models.contract.model_of`)."""
        from mabgrasp.models.contract import model_of

        n = int(source.n_arms)
        model = model_of(source)
        if model is not None:
            f = model.features()
            if f.dim == 2 and f.n_arms == n:
                return cls(n, budget, centers=f.centers, angles=f.angles(), seed=seed)
            if f.dim == 3 and f.n_arms == n:
                from mabgrasp.bandits.embedding import grasp_embedding

                approaches = f.approaches if f.approaches is not None else np.zeros_like(f.axes)
                return cls(
                    n, budget, seed=seed, embedding=grasp_embedding(f.centers, f.axes, approaches)
                )
        return cls(n, budget, seed=seed)
