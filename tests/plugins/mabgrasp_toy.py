"""A grasp model written outside mabgrasp, that reaches it only through the contract.

Registered by the entry point ``mabgrasp.models: toy`` of the ``mabgrasp-toy``
distribution beside this file (``tests/conftest.py`` puts this folder on the path
of the test process and of every process it starts, Ray's workers included).

An input is a ``*.toy`` JSON file ``{"n_arms": K, "best": b, "seed": s}``: ``K``
grasps on a circle of radius 10 cells, their axes tangent to it; arm ``k``'s P_F
falls off with its angular distance from arm ``b``,
``0.15 + 0.7 exp(-d^2 / 0.08)``, so near grasps succeed together as the
correlated kernels assume. Rewards are counter-based Bernoulli draws
(:class:`mabgrasp.bandits.BernoulliArms`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from mabgrasp.bandits import BernoulliArms
from mabgrasp.errors import ShapeError
from mabgrasp.models.contract import ArmFeatures, GraspModel

SUFFIXES = frozenset({".toy"})
RESULTS_VERSION = 1


def names() -> list[str]:
    return []


def check(path) -> None:
    build(path)


def order(files):
    return sorted(files)


class ToySampler:
    """The toy model's rewards; ``problem`` names the model (the contract's rule)."""

    def __init__(self, model: ToyModel, seed: int) -> None:
        self.problem = model
        self._arms = BernoulliArms(model.p_f, seed=seed * 1_000_003 + model.seed)

    @property
    def n_arms(self) -> int:
        return self._arms.n_arms

    def pull(self, arms: np.ndarray, pulls: np.ndarray) -> np.ndarray:
        return self._arms.pull(arms, pulls).astype(np.float64)


class ToyModel(GraspModel):
    kind = "toy"

    def __init__(self, n_arms: int, best: int, seed: int = 0) -> None:
        self.seed = int(seed)
        self.best = int(best)
        theta = 2 * np.pi * np.arange(n_arms) / n_arms
        self.centers = 10.0 * np.column_stack([np.cos(theta), np.sin(theta)])
        self.axes = np.column_stack([-np.sin(theta), np.cos(theta)])
        d = np.angle(np.exp(1j * (theta - theta[self.best])))
        self.p_f = 0.15 + 0.7 * np.exp(-(d**2) / 0.08)

    @property
    def n_arms(self) -> int:
        return int(self.p_f.size)

    def sampler(self, seed: int = 0, *, crn: bool = True) -> ToySampler:
        return ToySampler(self, seed)

    def features(self) -> ArmFeatures:
        return ArmFeatures(self.centers, self.axes, "cell")

    def grasp(self, arm: int) -> dict:
        return {"center": self.centers[arm].tolist(), "axis": self.axes[arm].tolist()}

    def fingerprint(self) -> str:
        return hashlib.sha256(self.p_f.tobytes()).hexdigest()

    def draw(self, ax, arms, labels=None) -> None:
        ax.scatter(self.centers[:, 0], self.centers[:, 1], c=self.p_f, s=8)
        for arm in arms:
            ax.plot(*self.centers[arm], "r*")


def build(spec, cfg=None, **options) -> ToyModel:
    try:
        d = json.loads(Path(spec).read_text())
        return ToyModel(int(d["n_arms"]), int(d["best"]), int(d.get("seed", 0)))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ShapeError(f"{spec}: not a toy model file ({exc})") from None
