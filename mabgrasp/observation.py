"""Observation model: occupancy map, measurement-noise map and noisy SDF values.

Following Laskey et al. (Sec. III), the robot sees the object through an
occupancy map (1 where the point cloud was observed, 0 where it was not) and a
measurement-noise map giving, per cell, the variance of zero-mean Gaussian
noise on the observed signed-distance value, drawn uniformly at random.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mabgrasp.errors import ConfigError
from mabgrasp.shapes import Shape


@dataclass(frozen=True)
class ObservationConfig:
    """How the object is observed.

    Parameters
    ----------
    noise_max : float
        Per-cell noise variances are drawn from ``U(0, noise_max)`` (cells^2).
    wedge_angle : float
        Angular width (rad) of a missing wedge of the point cloud, centred on the
        centre of mass: every cell whose bearing from the centre of mass lies
        within the wedge is unobserved. 0 disables it.
    wedge_direction : float
        Bearing (rad) of the wedge's bisector, measured from the +x axis.
    dropout : float
        Probability that any other cell is unobserved, in [0, 1).
    """

    noise_max: float = 0.1
    wedge_angle: float = math.pi / 6
    wedge_direction: float = math.pi / 4
    dropout: float = 0.05

    def __post_init__(self) -> None:
        for name in ("noise_max", "wedge_angle", "wedge_direction", "dropout"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{name} must be a finite number, got {v!r}")
        if self.noise_max < 0:
            raise ConfigError(f"noise_max must be >= 0, got {self.noise_max!r}")
        if not 0 <= self.wedge_angle < 2 * math.pi:
            raise ConfigError(f"wedge_angle must be in [0, 2*pi), got {self.wedge_angle!r}")
        if not 0 <= self.dropout < 1:
            raise ConfigError(f"dropout must be in [0, 1), got {self.dropout!r}")


@dataclass(frozen=True)
class Observation:
    """What the robot measured.

    Attributes
    ----------
    occupancy : (M, M) bool
        True where the cell was observed.
    noise_var : (M, M) float64
        Measurement-noise variance per cell (used where observed).
    sdf_obs : (M, M) float64
        Noisy SDF values; NaN where unobserved.
    """

    occupancy: np.ndarray = field(repr=False)
    noise_var: np.ndarray = field(repr=False)
    sdf_obs: np.ndarray = field(repr=False)

    @property
    def grid_size(self) -> int:
        return int(self.occupancy.shape[0])


def observe(shape: Shape, config: ObservationConfig, rng: np.random.Generator) -> Observation:
    """Simulate an observation of ``shape``.

    Parameters
    ----------
    shape : Shape
    config : ObservationConfig
    rng : numpy.random.Generator

    Returns
    -------
    Observation
    """
    m = shape.grid_size
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    bearing = np.arctan2(gy - shape.com[1], gx - shape.com[0])
    occ = np.ones((m, m), dtype=bool)
    if config.wedge_angle > 0:
        diff = np.angle(np.exp(1j * (bearing - config.wedge_direction)))
        occ &= np.abs(diff) > config.wedge_angle / 2
    if config.dropout > 0:
        occ &= rng.random((m, m)) >= config.dropout
    noise_var = rng.uniform(0.0, config.noise_max, size=(m, m))
    noise = rng.standard_normal((m, m)) * np.sqrt(noise_var)
    sdf_obs = np.where(occ, shape.sdf + noise, np.nan)
    return Observation(occupancy=occ, noise_var=noise_var, sdf_obs=sdf_obs)
