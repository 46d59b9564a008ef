"""Candidate parallel-jaw grasps (Laskey et al., Sec. IV-A).

Two generators (``CandidateConfig.generator``):

``"inside"`` (default, the paper's text)
    Centres uniform over the cells the estimated shape covers, axis angles
    uniform in [0, pi), jaws starting ``sqrt(2) M`` from the centre.

``"gaussian"`` (the MATLAB code, ``get_random_grasp.m`` of jeffmahler/GPIS)
    Axis angle ``U(0, 2 pi)``; centre ``normrnd(M/2, 5)`` drawn once and used
    for both coordinates, so every centre lies on the diagonal (``diagonal``;
    independent coordinates as an option); jaws start ``M/2`` from the centre.
    The code reset its generator (``rng(500)``) before drawing them, so one set
    serves every shape (``shared``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import ConfigError, check_bool, check_int, check_real
from mabgrasp.rng import TAG_CANDIDATES, generator

GENERATORS = ("inside", "gaussian")


@dataclass(frozen=True)
class CandidateConfig:
    """How the ``K`` candidate grasps are drawn.

    Parameters
    ----------
    generator : {"inside", "gaussian"}
        See the module docstring. Default ``"inside"``.
    center_sd : float
        ``gaussian``: std of the centre (cells). The code: 5.
    center_offset : float
        ``gaussian``: the centres' mean is the grid centre ``(M - 1) / 2`` plus
        this (cells, both axes). The code's mean ``M/2`` is in its 1-based
        indices, i.e. 0-based ``M/2 - 1`` (offset -0.5), where its
        standardisation put the object's centroid (see
        :class:`~mabgrasp.planar.standardise.ShapeConfig`); mabgrasp's shapes are
        centred at ``(M - 1) / 2`` unless standardised, so offset 0 keeps the
        same centres-to-object geometry for them.
    diagonal : bool
        ``gaussian``: one normal draw for both coordinates (the code), else two.
    radius_factor : float
        Jaws start ``radius_factor * M`` from the centre; 0 (default) means the
        generator's own (``inside``: sqrt(2); ``gaussian``: 1/2, the code's).
    shared : bool
        Draw the candidates from ``seed`` alone, so every shape gets the same
        set (the code); otherwise from the problem's seed.
    seed : int
        Seed of the shared set (the code's ``rng(500)``; numpy's stream is not
        MATLAB's, so only the law is reproduced).
    """

    generator: str = "inside"
    center_sd: float = 5.0
    center_offset: float = 0.0
    diagonal: bool = True
    radius_factor: float = 0.0
    shared: bool = False
    seed: int = 500

    def __post_init__(self) -> None:
        if self.generator not in GENERATORS:
            raise ConfigError(
                f"generator must be one of {', '.join(GENERATORS)}, got {self.generator!r}")
        for name, low in (("center_sd", 0.0), ("center_offset", None), ("radius_factor", 0.0)):
            object.__setattr__(self, name, check_real(name, getattr(self, name), low))
        for name in ("diagonal", "shared"):
            check_bool(name, getattr(self, name))
        object.__setattr__(self, "seed", check_int("seed", self.seed, 0))


@dataclass(frozen=True)
class CandidateGrasps:
    """``K`` grasp axes as plain arrays.

    Attributes
    ----------
    centers : (K, 2) float64
        Grasp-axis centres ``y`` in grid coordinates ``(x, y)``.
    angles : (K,) float64
        Axis angles ψ (rad): in [0, π) for ``inside``, [0, 2π) for ``gaussian``.
    start_radius : float
        Distance from the centre at which each jaw starts (``inside``:
        ``sqrt(2) * M``, so the jaws begin outside the workspace; ``gaussian``:
        ``M / 2``, the code's).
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


def gaussian_candidates(
    m: int, n_grasps: int, config: CandidateConfig, rng: np.random.Generator
) -> CandidateGrasps:
    """The code's candidates (``get_random_grasp.m``): see :class:`CandidateConfig`.

    Parameters
    ----------
    m : int
        Workspace size ``M``.
    n_grasps : int
        ``K >= 1``.
    config : CandidateConfig
    rng : numpy.random.Generator

    Returns
    -------
    CandidateGrasps
        Centres ``(K, 2)`` with mean ``(M - 1) / 2 + center_offset`` and std
        ``center_sd`` per coordinate (equal coordinates when ``diagonal``).
    """
    n_grasps = check_int("n_grasps", n_grasps, 1)
    draws = rng.standard_normal((n_grasps, 2))
    angles = 2.0 * math.pi * rng.random(n_grasps)
    mean = (m - 1) / 2.0 + config.center_offset
    cx = mean + config.center_sd * draws[:, 0]
    cy = cx if config.diagonal else mean + config.center_sd * draws[:, 1]
    centers = np.stack([cx, cy], axis=1)
    factor = config.radius_factor or 0.5
    return CandidateGrasps(centers=centers, angles=angles, start_radius=factor * m)


def make_candidates(
    mean_sdf: np.ndarray, n_grasps: int, config: CandidateConfig, rng: np.random.Generator
) -> CandidateGrasps:
    """Candidates by ``config.generator``; ``rng`` is replaced by a generator
    seeded with ``config.seed`` alone when ``config.shared``.

    Parameters
    ----------
    mean_sdf : (M, M) float
        Estimated SDF (used by ``inside``).
    n_grasps : int
    config : CandidateConfig
    rng : numpy.random.Generator
        The problem's stream (unused when ``shared``).

    Returns
    -------
    CandidateGrasps
    """
    if config.shared:
        rng = generator(config.seed, TAG_CANDIDATES)
    m = mean_sdf.shape[0]
    if config.generator == "gaussian":
        return gaussian_candidates(m, n_grasps, config, rng)
    cands = sample_candidates(mean_sdf, n_grasps, rng)
    if config.radius_factor:
        cands = CandidateGrasps(centers=cands.centers, angles=cands.angles,
                                start_radius=config.radius_factor * m)
    return cands
