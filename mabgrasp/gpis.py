"""Gaussian process implicit surfaces (GPIS).

GP regression of signed-distance values at the observed cells with per-cell
(heteroscedastic) noise, giving a posterior mean and full covariance over all
``M x M`` grid points (Williams & Fitzgibbon, "Gaussian process implicit
surfaces", 2006; Mahler et al., "GP-GPIS-OPT", 2015, as used by Laskey et al.).
Whole SDF grids are sampled exactly through a Cholesky factor of the posterior
covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import linalg

from mabgrasp.errors import ConfigError, MabgraspError
from mabgrasp.observation import Observation


@dataclass(frozen=True)
class GPISConfig:
    """GPIS hyper-parameters.

    Parameters
    ----------
    length_scale : float
        Squared-exponential length scale, in cells. The default 3 cells lets the
        surface bend around the Kimia-99 shapes at ``M = 40`` while still filling
        a missing wedge smoothly.
    signal_var : float
        Prior variance of the SDF residual about the prior mean (cells^2).
    noise_floor : float
        Lower bound on the per-cell noise variance; keeps the solve well posed
        where the noise map draws values near 0.
    prior : {"disc", "zero"}
        Prior mean: ``"disc"`` is the SDF of a disc at the observed centre with
        the observed mean radius (occluded regions revert to a round object);
        ``"zero"`` is the constant 0 (occluded regions revert to the boundary).
    jitter : float
        Initial diagonal jitter for the Cholesky factor of the posterior
        covariance; multiplied by 10 until the factorisation succeeds.
    """

    length_scale: float = 3.0
    signal_var: float = 4.0
    noise_floor: float = 1e-4
    prior: str = "disc"
    jitter: float = 1e-8

    def __post_init__(self) -> None:
        for name in ("length_scale", "signal_var", "noise_floor", "jitter"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"{name} must be a finite number > 0, got {v!r}")
        if self.prior not in ("disc", "zero"):
            raise ConfigError(f"prior must be 'disc' or 'zero', got {self.prior!r}")


def se_kernel(a: np.ndarray, b: np.ndarray, length_scale: float, signal_var: float) -> np.ndarray:
    """Squared-exponential kernel matrix.

    Parameters
    ----------
    a : (n, 2) float
    b : (m, 2) float

    Returns
    -------
    (n, m) float
        ``signal_var * exp(-|a_i - b_j|^2 / (2 length_scale^2))``.
    """
    d2 = (
        np.sum(a * a, axis=1)[:, None] + np.sum(b * b, axis=1)[None, :] - 2.0 * a @ b.T
    )
    np.maximum(d2, 0.0, out=d2)
    return signal_var * np.exp(-0.5 * d2 / length_scale**2)


def grid_se_kernel(m: int, length_scale: float, signal_var: float) -> np.ndarray:
    """:func:`se_kernel` over all cells of an ``M x M`` grid, row-major.

    The SE kernel factorises over the axes, so the ``(M^2, M^2)`` matrix is the
    Kronecker product of one ``(M, M)`` axis kernel with itself (no ``M^4``
    exponentials).
    """
    ax = np.arange(m, dtype=np.float64)
    k1 = np.exp(-0.5 * (ax[:, None] - ax[None, :]) ** 2 / length_scale**2)
    return signal_var * np.kron(k1, k1)


@dataclass(frozen=True)
class GPIS:
    """A fitted GPIS over the ``M x M`` grid.

    Attributes
    ----------
    mean : (M, M) float64
        Posterior mean SDF.
    chol : (M*M, M*M) float64
        Lower Cholesky factor of the posterior covariance (row-major grid order).
    var : (M, M) float64
        Posterior marginal variances.
    jitter : float
        Diagonal jitter that the factorisation needed.
    """

    mean: np.ndarray = field(repr=False)
    chol: np.ndarray = field(repr=False)
    var: np.ndarray = field(repr=False)
    jitter: float = 0.0

    @property
    def grid_size(self) -> int:
        return int(self.mean.shape[0])

    def sample(self, z: np.ndarray) -> np.ndarray:
        """SDF grids from standard-normal vectors.

        Parameters
        ----------
        z : (B, M*M) float
            Independent standard normals.

        Returns
        -------
        (B, M, M) float64
            ``mean + L z`` reshaped to grids.
        """
        z = np.atleast_2d(z)
        m = self.grid_size
        out = z @ self.chol.T
        out += self.mean.reshape(1, -1)
        return out.reshape(-1, m, m)

    def save_blur(self, path: str | Path, **kwargs) -> Path:
        """Save the GPIS-Blur picture as PNG; see :func:`mabgrasp.plotting.plot_gpis_blur`."""
        from mabgrasp.plotting import plot_gpis_blur

        return plot_gpis_blur(self, path, **kwargs)


def _prior_mean(points: np.ndarray, obs: Observation, kind: str) -> tuple[np.ndarray, np.ndarray]:
    occ = obs.occupancy
    if kind == "zero":
        return np.zeros(points.shape[0]), np.zeros(occ.sum())
    m = obs.grid_size
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    inside = occ & (obs.sdf_obs < 0)
    if inside.any():
        cx, cy = gx[inside].mean(), gy[inside].mean()
        radius = math.sqrt(inside.sum() / math.pi)
    else:
        cx = cy = (m - 1) / 2.0
        radius = 0.0
    mu = np.hypot(points[:, 0] - cx, points[:, 1] - cy) - radius
    return mu, mu.reshape(m, m)[occ]


def fit_gpis(obs: Observation, config: GPISConfig | None = None) -> GPIS:
    """Fit a GPIS to an observation.

    Parameters
    ----------
    obs : Observation
    config : GPISConfig, optional

    Returns
    -------
    GPIS
    """
    cfg = config or GPISConfig()
    m = obs.grid_size
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    occ = obs.occupancy.ravel()
    if not occ.any():
        raise MabgraspError("the observation has no observed cells; a GPIS needs data")
    y = obs.sdf_obs.ravel()[occ]
    mu_all, mu_obs = _prior_mean(pts, obs, cfg.prior)
    noise = np.maximum(obs.noise_var.ravel()[occ], cfg.noise_floor)
    # One grid kernel; the observed cells are a subset of the grid.
    cov = grid_se_kernel(m, cfg.length_scale, cfg.signal_var)
    k_ao = cov[:, occ]
    k_oo = k_ao[occ]
    k_oo[np.diag_indices_from(k_oo)] += noise
    c_oo = linalg.cho_factor(k_oo, lower=True, overwrite_a=True, check_finite=False)
    weights = linalg.cho_solve(c_oo, y - mu_obs, check_finite=False)
    mean = mu_all + k_ao @ weights
    # cov = K_aa - V^T V with V = L^{-1} K_oa. Only its lower triangle is
    # formed (a rank-k update, half a GEMM) and read: Cholesky uses no more.
    v = linalg.solve_triangular(c_oo[0], k_ao.T, lower=True, check_finite=False)
    cov -= linalg.blas.dsyrk(1.0, v, trans=1, lower=1)
    var = np.clip(np.diag(cov).copy(), 0.0, None)
    jitter = cfg.jitter * cfg.signal_var
    for _ in range(12):
        try:
            chol = linalg.cholesky(
                cov + jitter * np.eye(cov.shape[0]), lower=True, check_finite=False
            )
            break
        except linalg.LinAlgError:
            jitter *= 10.0
    else:
        raise MabgraspError("posterior covariance is not positive definite even with jitter")
    return GPIS(mean=mean.reshape(m, m), chol=chol, var=var.reshape(m, m), jitter=jitter)
