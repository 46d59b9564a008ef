"""Candidate parallel-jaw grasps (Laskey et al., Sec. IV-A)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import check_int


@dataclass(frozen=True)
class CandidateGrasps:
    """``K`` grasp axes as plain arrays.

    Attributes
    ----------
    centers : (K, 2) float64
        Grasp-axis centres ``y`` in grid coordinates ``(x, y)``.
    angles : (K,) float64
        Axis angles ψ in [0, π).
    start_radius : float
        Distance from the centre at which each jaw starts (``sqrt(2) * M``, so
        the jaws begin outside the workspace).
    """

    centers: np.ndarray = field(repr=False)
    angles: np.ndarray = field(repr=False)
    start_radius: float = 0.0

    def __len__(self) -> int:
        return int(self.angles.shape[0])

    def jaws(self, arms: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Jaw start positions ``j1 = y - r d`` and ``j2 = y + r d``.

        Returns
        -------
        j1, j2 : (n, 2) float64
        """
        c = self.centers if arms is None else self.centers[arms]
        a = self.angles if arms is None else self.angles[arms]
        d = np.stack([np.cos(a), np.sin(a)], axis=-1)
        return c - self.start_radius * d, c + self.start_radius * d


def sample_candidates(
    mean_sdf: np.ndarray, n_grasps: int, rng: np.random.Generator
) -> CandidateGrasps:
    """Draw candidate grasps around the object, as in the paper.

    Axis angles are uniform in [0, π). Axis centres are drawn uniformly from the
    grid cells that the estimated (GPIS mean) shape covers, with sub-cell jitter,
    so every axis passes through the object; jaws start on a circle of radius
    ``sqrt(2) M`` about the centre.

    Parameters
    ----------
    mean_sdf : (M, M) float
        Estimated SDF (the GPIS posterior mean).
    n_grasps : int
        ``K >= 1``.
    rng : numpy.random.Generator

    Returns
    -------
    CandidateGrasps
    """
    n_grasps = check_int("n_grasps", n_grasps, 1)
    m = mean_sdf.shape[0]
    ys, xs = np.nonzero(mean_sdf < 0.5)
    if xs.size == 0:
        ys, xs = np.nonzero(mean_sdf <= np.min(mean_sdf))
    pick = rng.integers(0, xs.size, size=int(n_grasps))
    jitter = rng.uniform(-0.5, 0.5, size=(int(n_grasps), 2))
    centers = np.stack([xs[pick], ys[pick]], axis=1).astype(np.float64) + jitter
    angles = rng.uniform(0.0, math.pi, size=int(n_grasps))
    return CandidateGrasps(centers=centers, angles=angles, start_radius=math.sqrt(2.0) * m)
