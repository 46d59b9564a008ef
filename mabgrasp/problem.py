"""A grasp problem: one object, its GPIS, candidate grasps and uncertainty.

``build_problem`` runs the front half of the pipeline (silhouette → observation →
GPIS → candidates) so that ``problem.sampler(seed)`` can pull arms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.gpis import GPIS, GPISConfig, fit_gpis
from mabgrasp.grasps import CandidateConfig, CandidateGrasps, make_candidates
from mabgrasp.memory import check_problem_fits
from mabgrasp.observation import Observation, ObservationConfig, observe
from mabgrasp.rng import TAG_PROBLEM, check_seed, generator
from mabgrasp.sampler import RewardSampler
from mabgrasp.shapes import Shape
from mabgrasp.uncertainty import Uncertainty


@dataclass(frozen=True)
class GraspProblem:
    """Everything the reward sampler needs about one object.

    Attributes
    ----------
    shape : Shape
        The true shape (used only to simulate the observation and for plots).
    observation : Observation
    gpis : GPIS
    candidates : CandidateGrasps
    uncertainty : Uncertainty
    jaw_width : float
        Gripper opening ``w_g`` in cells: contacts farther apart fail.
    com : (2,) float
        Centre of mass of the observed shape, about which poses rotate.
    """

    shape: Shape
    observation: Observation = field(repr=False)
    gpis: GPIS = field(repr=False)
    candidates: CandidateGrasps = field(repr=False)
    uncertainty: Uncertainty
    jaw_width: float
    com: np.ndarray = field(repr=False)

    @property
    def grid_size(self) -> int:
        return self.gpis.grid_size

    @property
    def n_arms(self) -> int:
        return len(self.candidates)

    def sampler(self, seed: int = 0, *, crn: bool = True, **kwargs) -> RewardSampler:
        """A :class:`~mabgrasp.sampler.RewardSampler` for this problem."""
        return RewardSampler(self, seed, crn=crn, **kwargs)


def build_problem(
    shape: Shape,
    *,
    n_grasps: int = 1000,
    seed: int = 0,
    uncertainty: Uncertainty | None = None,
    observation: ObservationConfig | None = None,
    gpis: GPISConfig | None = None,
    candidates: CandidateConfig | None = None,
    jaw_width: float | None = None,
) -> GraspProblem:
    """Observe ``shape``, fit its GPIS and draw ``n_grasps`` candidates.

    Parameters
    ----------
    shape : Shape
    n_grasps : int
        ``K >= 1`` (the paper: 1000).
    seed : int
        Seeds the observation noise and the candidates.
    uncertainty : Uncertainty, optional
        The paper's defaults when omitted.
    observation : ObservationConfig, optional
    gpis : GPISConfig, optional
    candidates : CandidateConfig, optional
        How the grasps are drawn (default: the paper's text, inside the shape).
    jaw_width : float, optional
        ``w_g`` in cells; default ``M`` (the whole workspace side).

    Returns
    -------
    GraspProblem

    Raises
    ------
    ConfigError
        A parameter is out of range, or the problem would not fit in memory
        (:func:`~mabgrasp.memory.check_problem_fits`).
    """
    n_grasps = check_int("n_grasps", n_grasps, 1)
    m = shape.grid_size
    check_problem_fits(m, n_grasps)
    width = float(m) if jaw_width is None else float(jaw_width)
    if not math.isfinite(width) or width <= 0:
        raise ConfigError(f"jaw_width must be a finite number > 0, got {jaw_width!r}")
    rng = generator(check_seed(seed), TAG_PROBLEM)
    obs = observe(shape, observation or ObservationConfig(), rng)
    model = fit_gpis(obs, gpis)
    cands = make_candidates(model.mean, n_grasps, candidates or CandidateConfig(), rng)
    inside = model.mean < 0
    if inside.any():
        ys, xs = np.nonzero(inside)
        com = np.array([xs.mean(), ys.mean()], dtype=np.float64)
    else:
        com = shape.com.astype(np.float64)
    return GraspProblem(
        shape=shape, observation=obs, gpis=model, candidates=cands,
        uncertainty=uncertainty or Uncertainty(), jaw_width=width, com=com,
    )
