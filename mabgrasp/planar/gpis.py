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

from mabgrasp.errors import ConfigError, MabgraspError, check_bool, check_real
from mabgrasp.planar.observation import Observation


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
    truncation : float
        Observed SDF values are clipped to ``[-truncation, truncation]`` cells
        before fitting (the code's TSDF: +/-10 cells on its 80-grid = 5 here).
        ``inf`` (default) keeps them as observed.
    gradients : bool
        Also condition on the SDF gradient at each observed point
        (``Observation.normals``; quadtree observations only), as the code's
        ``create_gpis`` did with ``useGradients``. The gradient observations'
        noise variance is the point's SDF noise variance over
        ``length_scale^2``: the code added the SDF noise to the kernel diagonal
        before forming the derivative blocks (``se_cov_derivative.m``), which
        gives exactly that. Where a value is clipped by ``truncation`` its
        gradient observation is 0 (the truncated SDF is flat there, as the
        code's normals were). Needs ``prior = "zero"``. Only the SDF is sampled;
        sampling the gradients jointly (the code's contact normals) is not done
        (``experiments/bench_protocols.py`` measures what it would cost).

    Notes
    -----
    The code's values (jeffmahler/GPIS ``run_grasp_bandit_experiment.m``:
    ``hyp.cov = [log(exp(2)), log(1)]``, zero mean) are ``length_scale = e^2``
    = 7.39 and signal variance 1 on its 80-grid, i.e. ``e^2 / 2`` = 3.69 cells
    and 0.25 cells^2 on the 40-grid it sampled (distances halve, variances
    quarter).
    """

    length_scale: float = 3.0
    signal_var: float = 4.0
    noise_floor: float = 1e-4
    prior: str = "disc"
    jitter: float = 1e-8
    truncation: float = math.inf
    gradients: bool = False

    def __post_init__(self) -> None:
        for name in ("length_scale", "signal_var", "noise_floor", "jitter"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), 0.0,
                                                      low_open=True))
        t = self.truncation
        # inf turns truncation off, which check_real (finite numbers only) refuses.
        if t != math.inf:
            t = check_real("truncation", t, 0.0, low_open=True)
        object.__setattr__(self, "truncation", float(t))
        if self.prior not in ("disc", "zero"):
            raise ConfigError(f"prior must be 'disc' or 'zero', got {self.prior!r}")
        check_bool("gradients", self.gradients)
        if self.gradients and self.prior != "zero":
            raise ConfigError("gradients needs prior = 'zero'")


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
        """Save the GPIS-Blur picture as PNG.

        See :func:`mabgrasp.planar.plotting.plot_gpis_blur`.
        """
        from mabgrasp.planar.plotting import plot_gpis_blur

        return plot_gpis_blur(self, path, **kwargs)


def _disc(obs: Observation) -> tuple[float, float, float]:
    """Centre and radius of the disc prior: the observed inside cells' centre
    and the radius of a disc of their area (dense), or the centre of the inside
    points and their median surface distance (quadtree points)."""
    m = obs.grid_size
    if obs.points is not None:
        inside = obs.values < 0
        if not inside.any():
            return (m - 1) / 2.0, (m - 1) / 2.0, 0.0
        cx, cy = obs.points[inside].mean(axis=0)
        near = np.abs(obs.values) < 1.0
        near = near if near.any() else inside
        r = float(np.median(np.hypot(obs.points[near, 0] - cx, obs.points[near, 1] - cy)))
        return float(cx), float(cy), r
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    inside = obs.occupancy & (obs.sdf_obs < 0)
    if not inside.any():
        return (m - 1) / 2.0, (m - 1) / 2.0, 0.0
    return float(gx[inside].mean()), float(gy[inside].mean()), math.sqrt(inside.sum() / math.pi)


def _training_set(obs: Observation, cfg: GPISConfig, grid_pts: np.ndarray, grid_cov: np.ndarray):
    """Prior mean on the grid, cross-covariance grid-training, training
    covariance with noise and centred targets.

    Returns
    -------
    mu_all : (M*M,), k_ao : (M*M, n), k_oo : (n, n), resid : (n,)
    """
    ell, sv = cfg.length_scale, cfg.signal_var
    if obs.points is None:
        if cfg.gradients:
            raise ConfigError("gradients needs point observations (observation model 'quadtree')")
        occ = obs.occupancy.ravel()
        if not occ.any():
            raise MabgraspError("the observation has no observed cells; a GPIS needs data")
        x_obs = grid_pts[occ]
        y = obs.sdf_obs.ravel()[occ]
        noise = obs.noise_var.ravel()[occ]
    else:
        if obs.points.shape[0] == 0:
            raise MabgraspError("the observation has no observed points; a GPIS needs data")
        x_obs, y, noise = obs.points, obs.values, obs.point_var
    y = np.clip(y, -cfg.truncation, cfg.truncation)
    noise = np.maximum(noise, cfg.noise_floor)
    if cfg.prior == "zero":
        mu_all, mu_obs = np.zeros(grid_pts.shape[0]), np.zeros(y.size)
    else:
        cx, cy, r = _disc(obs)
        mu_all = np.hypot(grid_pts[:, 0] - cx, grid_pts[:, 1] - cy) - r
        mu_obs = np.hypot(x_obs[:, 0] - cx, x_obs[:, 1] - cy) - r
    if obs.points is None:
        # The observed cells are a subset of the grid: slice the grid kernel.
        k_ao = grid_cov[:, occ]
        k_oo = k_ao[occ]
    else:
        k_ao = se_kernel(grid_pts, x_obs, ell, sv)
        k_oo = se_kernel(x_obs, x_obs, ell, sv)
    k_oo[np.diag_indices_from(k_oo)] += noise
    resid = y - mu_obs
    if cfg.gradients:
        if obs.normals is None:
            raise ConfigError("gradients needs observed normals (observation model 'quadtree')")
        k_ao, k_oo = _with_gradients(grid_pts, x_obs, k_ao, k_oo, noise, ell, sv)
        # The gradient of the truncated SDF: 0 where the values were clipped
        # (the code took its normals from the truncated TSDF).
        flat = np.abs(obs.values) >= cfg.truncation
        grads = np.where(flat[:, None], 0.0, obs.normals)
        resid = np.concatenate([resid, grads[:, 0], grads[:, 1]])
    return mu_all, k_ao, k_oo, resid


def _with_gradients(grid_pts, x_obs, k_ao, k_oo, noise, ell, sv):
    """Extend the SE kernels with gradient observations at ``x_obs``.

    ``cov(f(a), d_e f(b)) = (a_e - b_e) / ell^2 k(a, b)`` and
    ``cov(d_d f(a), d_e f(b)) = (delta_de / ell^2 - (a_d - b_d)(a_e - b_e) / ell^4) k(a, b)``.
    """
    n = x_obs.shape[0]
    k = k_oo.copy()
    k[np.diag_indices_from(k)] -= noise
    diff = x_obs[:, None, :] - x_obs[None, :, :]
    inv = 1.0 / ell**2
    big = np.empty((3 * n, 3 * n))
    big[:n, :n] = k_oo
    for e in range(2):
        fe = diff[:, :, e] * inv * k
        big[:n, n * (e + 1):n * (e + 2)] = fe
        big[n * (e + 1):n * (e + 2), :n] = fe.T
        for d in range(2):
            dd = ((d == e) * inv - diff[:, :, d] * diff[:, :, e] * inv * inv) * k
            big[n * (d + 1):n * (d + 2), n * (e + 1):n * (e + 2)] = dd
    big[np.arange(n, 3 * n), np.arange(n, 3 * n)] += np.tile(noise * inv, 2)
    gdiff = grid_pts[:, None, :] - x_obs[None, :, :]
    cross = [k_ao] + [gdiff[:, :, e] * inv * k_ao for e in range(2)]
    return np.concatenate(cross, axis=1), big


def fit_gpis(obs: Observation, config: GPISConfig | None = None) -> GPIS:
    """Fit a GPIS to an observation.

    Parameters
    ----------
    obs : Observation
        Grid cells (``dense``) or off-grid points (``quadtree``).
    config : GPISConfig, optional

    Returns
    -------
    GPIS
    """
    cfg = config or GPISConfig()
    m = obs.grid_size
    gx, gy = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(m, dtype=np.float64))
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    cov = grid_se_kernel(m, cfg.length_scale, cfg.signal_var)
    mu_all, k_ao, k_oo, resid = _training_set(obs, cfg, pts, cov)
    c_oo = linalg.cho_factor(k_oo, lower=True, overwrite_a=True, check_finite=False)
    weights = linalg.cho_solve(c_oo, resid, check_finite=False)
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
