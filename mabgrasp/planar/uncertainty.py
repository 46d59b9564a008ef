"""Pose, approach and friction uncertainty (Laskey et al., Sec. III).

Adding an uncertainty parameter touches this module and the reward kernel's
pack (:func:`mabgrasp.planar.quality.reward.pack_reward_kernel`), nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mabgrasp.errors import ConfigError, check_real

#: Friction laws, by name.
FRICTION_LAWS = ("normal", "uniform")
#: Centres of the pose rotation, by name.
POSE_CENTERS = ("com", "grid")


@dataclass(frozen=True)
class Uncertainty:
    """Uncertainty of everything but the shape.

    The defaults are the paper's text (Sec. VI); the authors' code used other
    values (see :mod:`mabgrasp.config.presets`).

    Parameters
    ----------
    sigma_psi : float
        Std of the grasp-axis angle ψ (rad). Default 0.2. 0 with ``sigma_y = 0``
        switches approach noise off (the grasp line is fixed).
    sigma_y : float
        Std of each coordinate of the grasp centre y (cells). Default 3.
    sigma_mu : float
        Std of the friction coefficient μ under the ``"normal"`` law. Default 0.4.
    mu_mean : float
        Mean friction coefficient under the ``"normal"`` law. Default 0.5.
    sigma_phi : float
        Std of the object rotation φ about its centre of mass (rad). Default 0.3.
    sigma_t : float
        Std of each coordinate of the object translation t (cells). Default 3.
    friction : {"normal", "uniform"}
        ``"normal"``: N(mu_mean, sigma_mu²) truncated at 0 (negative draws are
        redrawn: the paper's "truncated"). ``"uniform"``: U[mu_low, mu_high],
        drawn per (grasp, sample), as the authors' code did (μ = 0.5 + 0.4 U).
    mu_low, mu_high : float
        Bounds of the uniform law, ``0 <= mu_low <= mu_high``. Default [0.5, 0.9].
    pose_cov : 3x3 nested tuple of float, optional
        Covariance of the pose perturbation ``(t_x, t_y, φ)`` in cells² and
        rad²; replaces ``sigma_t`` and ``sigma_phi`` when given. Must be
        symmetric positive semi-definite. The code's is diag(1, 1, 0.03).
    pose_center : {"com", "grid"}
        What the object rotates about: its (estimated) centre of mass, or the
        centre of the workspace grid, ``((M - 1) / 2, (M - 1) / 2)``, as the
        authors' code rotated the sampled SDF image (``imrotate``) before
        translating it.
    """

    sigma_psi: float = 0.2
    sigma_y: float = 3.0
    sigma_mu: float = 0.4
    mu_mean: float = 0.5
    sigma_phi: float = 0.3
    sigma_t: float = 3.0
    friction: str = "normal"
    mu_low: float = 0.5
    mu_high: float = 0.9
    pose_cov: tuple | None = None
    pose_center: str = "com"

    def __post_init__(self) -> None:
        for name in ("sigma_psi", "sigma_y", "sigma_mu", "mu_mean", "sigma_phi", "sigma_t",
                     "mu_low", "mu_high"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), 0.0))
        if self.friction not in FRICTION_LAWS:
            raise ConfigError(f"friction must be one of {', '.join(FRICTION_LAWS)}, "
                              f"got {self.friction!r}")
        if self.mu_low > self.mu_high:
            raise ConfigError(f"mu_low must be <= mu_high, got [{self.mu_low!r}, "
                              f"{self.mu_high!r}]")
        if self.pose_center not in POSE_CENTERS:
            raise ConfigError(f"pose_center must be one of {', '.join(POSE_CENTERS)}, "
                              f"got {self.pose_center!r}")
        if self.pose_cov is not None:
            object.__setattr__(self, "pose_cov", _check_cov(self.pose_cov))

    def pose_sqrt(self) -> np.ndarray:
        """A square root ``S`` of the pose covariance (``S S^T = Σ``).

        The pose perturbation is ``(t_x, t_y, φ) = S z`` with ``z`` three standard
        normals. Diagonal covariances give the diagonal of standard deviations
        exactly, so ``pose_cov = diag(σt², σt², σφ²)`` and the ``sigma_t`` /
        ``sigma_phi`` fields give the same samples.

        Returns
        -------
        (3, 3) float64
        """
        if self.pose_cov is None:
            return np.diag([self.sigma_t, self.sigma_t, self.sigma_phi]).astype(np.float64)
        cov = np.array(self.pose_cov, dtype=np.float64)
        if np.count_nonzero(cov - np.diag(np.diag(cov))) == 0:
            return np.diag(np.sqrt(np.diag(cov)))
        w, v = np.linalg.eigh(cov)
        return v * np.sqrt(np.clip(w, 0.0, None))[None, :]


def _check_cov(cov) -> tuple:
    try:
        a = np.array(cov, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"pose_cov must be a 3x3 matrix of numbers, got {cov!r}") from None
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ConfigError(f"pose_cov must be a finite 3x3 matrix, got {cov!r}")
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(a).max()))):
        raise ConfigError(f"pose_cov must be symmetric, got {cov!r}")
    w = np.linalg.eigvalsh(a)
    if w.min() < -1e-10 * max(1.0, float(w.max())):
        raise ConfigError(f"pose_cov must be positive semi-definite (smallest eigenvalue "
                          f"{w.min():.3g}), got {cov!r}")
    return tuple(tuple(float(x) for x in row) for row in a)
