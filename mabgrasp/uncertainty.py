"""Pose, approach and friction uncertainty (Laskey et al., Sec. III)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mabgrasp.errors import ConfigError


@dataclass(frozen=True)
class Uncertainty:
    """Gaussian uncertainty of everything but the shape.

    The defaults are the paper's.

    Parameters
    ----------
    sigma_psi : float
        Std of the grasp-axis angle ψ (rad). Default 0.2.
    sigma_y : float
        Std of each coordinate of the grasp centre y (cells). Default 3.
    sigma_mu : float
        Std of the friction coefficient μ. Default 0.4.
    mu_mean : float
        Mean friction coefficient. Default 0.5. The friction law is the normal
        truncated at 0: negative draws are redrawn (the paper's "truncated").
    sigma_phi : float
        Std of the object rotation φ about its centre of mass (rad). Default 0.3.
    sigma_t : float
        Std of each coordinate of the object translation t (cells). Default 3.
    """

    sigma_psi: float = 0.2
    sigma_y: float = 3.0
    sigma_mu: float = 0.4
    mu_mean: float = 0.5
    sigma_phi: float = 0.3
    sigma_t: float = 3.0

    def __post_init__(self) -> None:
        for name in ("sigma_psi", "sigma_y", "sigma_mu", "mu_mean", "sigma_phi", "sigma_t"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"{name} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ConfigError(f"{name} must be finite, got {v!r}")
            if v < 0:
                raise ConfigError(f"{name} must be >= 0, got {v!r}")
