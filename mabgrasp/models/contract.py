"""The grasp-model contract: the one interface between a model and the planner.

Laskey et al. (CASE 2015, Sec. III) model each of ``K`` candidate grasps as a
Bernoulli arm whose success probability ``P_F`` is the probability of force
closure under shape, pose, approach and friction uncertainty. Everything above
the model (posteriors, policies, the planner, the batch and split schemes,
datasets, the store, jobs and experiments) needs exactly this of a model:

- ``n_arms``: ``K``;
- ``sampler(seed, crn=...)``: a :class:`RewardSource` whose ``pull(arms, pulls)``
  returns the rewards of the ``pulls[i]``-th pull of ``arms[i]``, a pure
  function of ``(seed, arm, pull index)`` (counter streams, :mod:`mabgrasp.rng`),
  so a pull means the same on any process or worker count;
- ``features()``: each arm's grasp centre and closing axis, for the correlated
  kernels (Mahler et al., Dex-Net 1.0, ICRA 2016, Sec. V);
- ``grasp(arm)``: the arm's geometry, JSON-ready, for output;
- ``fingerprint()``: a digest of everything that determines the rewards, for
  the result store;
- ``draw(ax, arms)``: a picture of the object with some arms drawn on it.

A model is declared by subclassing :class:`GraspModel`; a reward source by
satisfying :class:`RewardSource`, and for the planner's fused loops also
:class:`CachedRewards` (cheap lookups) or :class:`LiveRewards` (rewards
evaluated inside numba, :mod:`mabgrasp.models.live`). Nothing above the
model imports a model's own modules:
:func:`mabgrasp.models.registry.build_model` picks the model from the input.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from mabgrasp.errors import ConfigError

__all__ = [
    "ArmFeatures",
    "CachedRewards",
    "GraspModel",
    "LiveRewards",
    "RewardSource",
    "check_pulls",
    "model_of",
]


class RewardSource(Protocol):
    """Reproducible Bernoulli rewards of ``K`` arms.

    Attributes
    ----------
    n_arms : int
        ``K >= 1``.
    """

    @property
    def n_arms(self) -> int: ...

    def pull(self, arms: np.ndarray, pulls: np.ndarray) -> np.ndarray:
        """Rewards of the ``pulls[i]``-th pull of arm ``arms[i]``.

        Parameters
        ----------
        arms : (n,) int64
            Arm indices in ``[0, K)``.
        pulls : (n,) int64
            Pull indices ``>= 0``; the same ``(arm, pull)`` always gives the same
            reward under one seed.

        Returns
        -------
        (n,) float64
            0.0 or 1.0 (force closure failed or held).
        """
        ...


@runtime_checkable
class CachedRewards(Protocol):
    """A reward source whose rewards are cheap lookups (outcome tables,
    synthetic arms): the fused loop caches them ahead, a row per arm."""

    def rewards_ahead(
        self, arms: np.ndarray, starts: np.ndarray, width: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rewards of pulls ``starts[i] ... starts[i] + width - 1`` of ``arms[i]``.

        Returns
        -------
        rewards : (n, width) uint8
        lengths : (n,) int64
            How many of each row are valid.
        """
        ...


@runtime_checkable
class LiveRewards(Protocol):
    """A reward source that evaluates single rewards inside numba (the planar
    sampler on its cached shape grids), for the live fused loop."""

    def live_rewards(self) -> tuple | None:
        """Its evaluator's inputs, a ``NamedTuple`` registered with
        :data:`mabgrasp.models.live.live_reward`, current as of this call (ask
        again after a Python pull, which may have grown them); None when it has
        none (then the fused loop is not used)."""
        ...


@dataclass(frozen=True)
class ArmFeatures:
    """Grasp centres and closing axes of ``K`` arms, in the model's frame.

    Attributes
    ----------
    centers : (K, d) float64
        Grasp centres, ``d = 2`` (planar, grid cells) or ``3`` (metres).
    axes : (K, d) float64
        Unit closing axes; ``a`` and ``-a`` are the same parallel-jaw grasp.
    unit : str
        Length unit of ``centers``: ``"cell"`` or ``"m"``.
    planar_angles : (K,) float64, optional
        Planar models only: the axis angles (rad) the model itself holds, so a
        kernel reads them exactly rather than through ``arctan2`` of ``axes``.
    approaches : (K, 3) float64, optional
        3D models: unit approach directions of the gripper.
    """

    centers: np.ndarray = field(repr=False)
    axes: np.ndarray = field(repr=False)
    unit: str = "cell"
    planar_angles: np.ndarray | None = field(default=None, repr=False)
    approaches: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(self.centers, dtype=np.float64)
        a = np.ascontiguousarray(self.axes, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] not in (2, 3) or a.shape != c.shape or c.shape[0] < 1:
            raise ConfigError(
                f"centers and axes must both be (K, 2) or (K, 3), got {c.shape} and {a.shape}"
            )
        if not (np.isfinite(c).all() and np.isfinite(a).all()):
            raise ConfigError("grasp centres and axes must be finite")
        norms = np.linalg.norm(a, axis=1)
        if not np.allclose(norms, 1.0, atol=1e-6):
            raise ConfigError("grasp axes must be unit vectors")
        if self.unit not in ("cell", "m"):
            raise ConfigError(f"unit must be 'cell' or 'm', got {self.unit!r}")
        if self.planar_angles is not None:
            ang = np.ascontiguousarray(self.planar_angles, dtype=np.float64)
            if c.shape[1] != 2 or ang.shape != (c.shape[0],):
                raise ConfigError(f"planar_angles must be (K,) for planar grasps, got {ang.shape}")
            object.__setattr__(self, "planar_angles", ang)
        if self.approaches is not None:
            p = np.ascontiguousarray(self.approaches, dtype=np.float64)
            if c.shape[1] != 3 or p.shape != c.shape:
                raise ConfigError(f"approaches must be (K, 3) for 3D grasps, got {p.shape}")
            object.__setattr__(self, "approaches", p)
        object.__setattr__(self, "centers", c)
        object.__setattr__(self, "axes", a)

    @property
    def n_arms(self) -> int:
        return int(self.centers.shape[0])

    @property
    def dim(self) -> int:
        return int(self.centers.shape[1])

    def angles(self) -> np.ndarray:
        """Planar axis angles (rad), for ``d = 2`` only: ``planar_angles`` when
        given, else ``arctan2`` of the axes in ``[0, pi)``.

        Returns
        -------
        (K,) float64
        """
        if self.dim != 2:
            raise ConfigError("axis angles are defined for planar grasps only")
        if self.planar_angles is not None:
            return self.planar_angles
        return np.mod(np.arctan2(self.axes[:, 1], self.axes[:, 0]), np.pi)


class GraspModel(abc.ABC):
    """One object's candidate grasps and their reward model.

    Subclasses set :attr:`kind` and implement every abstract member. See the
    module docstring for what each member means to the layers above.
    """

    #: Name of the model family (``"planar"``, ``"mesh"``, ...), recorded in results.
    kind: ClassVar[str] = ""

    @property
    @abc.abstractmethod
    def n_arms(self) -> int:
        """``K``, the number of candidate grasps."""

    @abc.abstractmethod
    def sampler(self, seed: int = 0, *, crn: bool = True) -> RewardSource:
        """A reward source whose draws are a pure function of ``(seed, arm, pull)``.

        Parameters
        ----------
        seed : int
            Seed of every draw.
        crn : bool
            Common random numbers: the ``j``-th pull of every arm shares its
            shape and pose sample (each arm's rewards stay i.i.d.).
        """

    @abc.abstractmethod
    def features(self) -> ArmFeatures:
        """Every arm's grasp centre and closing axis."""

    @abc.abstractmethod
    def grasp(self, arm: int) -> dict[str, Any]:
        """The geometry of ``arm`` as plain JSON-ready values, in the model's frame."""

    @abc.abstractmethod
    def fingerprint(self) -> str:
        """A hex digest of everything that determines the rewards (the store's key)."""

    @abc.abstractmethod
    def draw(self, ax: Any, arms: Sequence[int], labels: Sequence[str] | None = None) -> None:
        """Draw the object with ``arms`` on a matplotlib axes, each in its own
        colour (best first), with a legend of ``labels`` when given."""

    def plot(self, path: str | Path, result: Any, output: dict[str, Any], spec: Any) -> Path:
        """Save the plan's picture as PNG: :meth:`draw` of the chosen arm (models
        may add panels, e.g. the input image).

        Parameters
        ----------
        path : str or Path
        result : PlanResult
        output : dict
            The plan's ``--json`` object (:func:`mabgrasp.planning.output.plan_json`).
        spec : str, Path or object
            The input as given.
        """
        from mabgrasp.pictures import pyplot, save_figure

        fig, ax = pyplot().subplots(figsize=(4.5, 4.5))
        self.draw(ax, [result.best_arm], [f"{result.policy}: P_F {result.p_f:.2f}"])
        ax.set_title(f"{self.name} ({result.pulls} pulls)", fontsize=9)
        return save_figure(fig, path)

    @property
    def requested_arms(self) -> int:
        """Candidate grasps asked for; more than :attr:`n_arms` when the model's
        candidate sampler ran dry (default: ``n_arms``)."""
        return self.n_arms

    @property
    def name(self) -> str:
        """The object's name in messages (default: the model kind)."""
        return self.kind

    def frames(
        self, arm: int, grasp: dict[str, Any] | None, *, pixel_size: float | None = None
    ) -> dict[str, Any]:
        """Further frames of ``arm``'s grasp for output (default: none).

        A model read from an image returns its ``pixel`` frame and, given
        ``pixel_size`` (metres per pixel), its ``metric`` frame; a model in
        metres needs none.
        """
        return {}


def check_pulls(arms: Any, pulls: Any, n_arms: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The (arm, pull index) pairs of a :meth:`RewardSource.pull`, checked.

    Parameters
    ----------
    arms, pulls : (n,) int
        Arm indices in ``[0, n_arms)`` and pull indices ``>= 0``.
    n_arms : int

    Returns
    -------
    arms, pulls : (n,) int64, contiguous
    j_hi : int
        The largest pull index (-1 when there is none).

    Raises
    ------
    ConfigError
        Lengths differ, or an index is out of range.
    """
    arms = np.ascontiguousarray(arms, dtype=np.int64).ravel()
    pulls = np.ascontiguousarray(pulls, dtype=np.int64).ravel()
    if arms.shape != pulls.shape:
        raise ConfigError("arms and pulls must have the same length")
    if arms.size == 0:
        return arms, pulls, -1
    if arms.size == 1:
        # Sequential policies pull one at a time: plain scalar checks.
        a_lo = a_hi = int(arms[0])
        j_lo = j_hi = int(pulls[0])
    else:
        a_lo, a_hi = int(arms.min()), int(arms.max())
        j_lo, j_hi = int(pulls.min()), int(pulls.max())
    if a_lo < 0 or a_hi >= n_arms:
        raise ConfigError(f"arm indices must be in [0, {n_arms})")
    if j_lo < 0:
        raise ConfigError("pull indices must be >= 0")
    return arms, pulls, j_hi


def model_of(source: object) -> GraspModel | None:
    """The grasp model behind a reward source, or None (synthetic arms, tables).

    A source names its model in its ``problem`` attribute (a
    :class:`GraspModel`, or None); anything else there is not a model.
    """
    model = getattr(source, "problem", None)
    return model if isinstance(model, GraspModel) else None
