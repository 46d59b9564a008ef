"""A grasp problem: one object, its GPIS, candidate grasps and uncertainty.

``build_problem`` runs the front half of the pipeline (silhouette → observation →
GPIS → candidates) so that ``problem.sampler(seed)`` can pull arms.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.models.contract import ArmFeatures, GraspModel
from mabgrasp.planar.gpis import GPIS, GPISConfig, fit_gpis
from mabgrasp.planar.grasps import CandidateConfig, CandidateGrasps, make_candidates
from mabgrasp.planar.memory import check_problem_fits
from mabgrasp.planar.observation import Observation, ObservationConfig, observe
from mabgrasp.planar.sampler import RewardSampler
from mabgrasp.planar.shapes import Shape
from mabgrasp.planar.uncertainty import Uncertainty
from mabgrasp.rng import TAG_PROBLEM, check_seed, generator


@dataclass(frozen=True)
class GraspProblem(GraspModel):
    """Everything the reward sampler needs about one object: the planar grasp model.

    Implements :class:`~mabgrasp.models.contract.GraspModel` (``kind = "planar"``).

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

    kind = "planar"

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
        """A :class:`~mabgrasp.planar.sampler.RewardSampler` for this problem."""
        return RewardSampler(self, seed, crn=crn, **kwargs)

    def features(self) -> ArmFeatures:
        """Axis centres (cells) and unit axes ``(cos psi, sin psi)`` of every candidate."""
        cand = self.candidates
        axes = np.column_stack([np.cos(cand.angles), np.sin(cand.angles)])
        return ArmFeatures(cand.centers, axes, "cell", planar_angles=cand.angles)

    def grasp(self, arm: int) -> dict[str, Any]:
        """Jaw start points and contacts of ``arm`` on the GPIS mean shape (grid units).

        In numpy (:mod:`mabgrasp.planar.quality.geometry`): one grasp needs no
        compiled kernel.
        """
        from mabgrasp.planar.quality.geometry import grasp_contacts

        cand = self.candidates
        j1, j2 = cand.jaws(np.array([arm]))
        ok, c1, _, c2, _ = grasp_contacts(self.gpis.mean, cand.centers[arm],
                                          float(cand.angles[arm]), cand.start_radius)
        contacts = [c1.tolist(), c2.tolist()] if ok else None
        return {"j1": j1[0].tolist(), "j2": j2[0].tolist(), "contacts": contacts}

    def fingerprint(self) -> str:
        """SHA-256 of the GPIS (mean and Cholesky factor), the candidates, the
        uncertainty, the jaw width and the centre of mass: all the rewards read."""
        h = hashlib.sha256(b"planar\0")
        for a in (self.gpis.mean, self.gpis.chol, self.candidates.centers,
                  self.candidates.angles, self.com):
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        h.update(repr((self.uncertainty, self.jaw_width, self.candidates.start_radius)).encode())
        return h.hexdigest()

    @property
    def name(self) -> str:
        return self.shape.name

    def frames(
        self, arm: int, grasp: dict[str, Any] | None, *, pixel_size: float | None = None
    ) -> dict[str, Any]:
        """``pixel`` and (with ``pixel_size``) ``metric`` frames of the grasp
        (:func:`mabgrasp.planar.frames.frame_objects`)."""
        from mabgrasp.planar.frames import frame_objects

        return frame_objects(self, arm, grasp, pixel_size)

    def plot(self, path: str | Path, result: Any, output: dict[str, Any], spec: Any) -> Path:
        """The workspace's GPIS-Blur with the grasp, and the input image with it
        (:func:`mabgrasp.planar.plotting.plot_plan`)."""
        from mabgrasp.planar.plotting import plot_plan

        return plot_plan(self, result, output.get("pixel"), spec, path)

    def draw(self, ax: Any, arms: Sequence[int], labels: Sequence[str] | None = None) -> None:
        """The GPIS-Blur picture with ``arms`` drawn on it (:data:`GRASP_COLOURS`)."""
        from mabgrasp.planar.plotting import GRASP_COLOURS, draw_blur, draw_grasp

        draw_blur(ax, self.gpis)
        for i, arm in enumerate(arms):
            draw_grasp(ax, self.grasp(int(arm)), GRASP_COLOURS[i % len(GRASP_COLOURS)],
                       labels[i] if labels is not None else None)
        if labels is not None:
            ax.legend(fontsize=6, loc="lower left", framealpha=0.8)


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
        (:func:`~mabgrasp.planar.memory.check_problem_fits`).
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
