"""Shape uncertainty in 3D: the SDF as a Gaussian field with Kronecker structure.

Following the GPIS shape model of Laskey et al. for volumes, the sampled signed
distance is ``sdf(x) = m(x) + delta(x)``: ``m`` is the mean (the mesh's own SDF,
which the observation is taken to agree with), and ``delta`` a zero-mean
Gaussian field

    Cov(delta(x), delta(y)) = s(x) s(y) k(x_1 - y_1) k(x_2 - y_2) k(x_3 - y_3),
    k(r) = exp(-r^2 / (2 l^2)),

a separable squared-exponential correlation of length ``l`` times a standard
deviation that is ``sensor_noise`` on observed surface and grows to
``shape_noise`` away from it:

    s(x)^2 = sn^2 + (su^2 - sn^2) (1 - exp(-d(x)^2 / (2 l^2))),

``d(x)`` the distance to the nearest point the camera saw
(:mod:`mabgrasp.mesh.camera`).

``delta`` lives on its own grid of spacing ``<= l / 2`` over the SDF grid's box
and is read by trilinear interpolation; the covariance above is that of its
nodes. Because the correlation is separable on a regular grid, its matrix is
``K_1 (x) K_2 (x) K_3`` (Kronecker), and with ``K_a = L_a L_a^T`` (eigen-
decomposition, tiny negative eigenvalues clipped) a sample is
``s * ((L_1 (x) L_2 (x) L_3) z)``: three small matrix products on the grid's axes,
``O(N (n_1 + n_2 + n_3))`` for ``N`` nodes, instead of the ``O(N^3)`` Cholesky of
an exact GP on ``N ~ 10^4 .. 10^5`` nodes (Saatci, PhD thesis, Cambridge 2011,
Ch. 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["ShapeField", "build_field"]

#: Most nodes of the perturbation grid (its spacing grows beyond).
MAX_NODES = 60_000


@dataclass(frozen=True)
class ShapeField:
    """The perturbation field's grid, factors and standard deviations.

    Attributes
    ----------
    origin : (3,) float64
        Node ``(0, 0, 0)`` (m).
    cell : float
        Node spacing (m).
    factors : tuple of three (n_a, n_a) float64
        ``L_a`` with ``L_a L_a^T = K_a``.
    std : (n_1, n_2, n_3) float64
        ``s(x)`` at the nodes (m).
    length_scale : float
    """

    origin: np.ndarray
    cell: float
    factors: tuple = field(repr=False)
    std: np.ndarray = field(repr=False)
    length_scale: float = 0.01

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.std.shape)

    @property
    def size(self) -> int:
        return int(self.std.size)

    def sample(self, z: np.ndarray) -> np.ndarray:
        """Field samples from standard normals.

        Parameters
        ----------
        z : (B, N) float64
            ``N = size`` standard normals per sample.

        Returns
        -------
        (B, n_1, n_2, n_3) float32
        """
        b = z.shape[0]
        n1, n2, n3 = self.shape
        y = z.reshape(b, n1, n2, n3)
        l1, l2, l3 = self.factors
        y = np.einsum("ia,bajk->bijk", l1, y, optimize=True)
        y = np.einsum("ja,biak->bijk", l2, y, optimize=True)
        y = y @ l3.T
        return (y * self.std).astype(np.float32)

    def covariance(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """The stated covariance between nodes ``i`` and ``j`` ((n, 3) int each)."""
        out = self.std[tuple(i.T)] * self.std[tuple(j.T)]
        for a in range(3):
            d = (i[:, a] - j[:, a]) * self.cell
            out = out * np.exp(-0.5 * (d / self.length_scale) ** 2)
        return out


def _factor(n: int, cell: float, ell: float) -> np.ndarray:
    x = np.arange(n) * cell
    k = np.exp(-0.5 * ((x[:, None] - x[None, :]) / ell) ** 2)
    lam, u = np.linalg.eigh(k)
    return u * np.sqrt(np.clip(lam, 0.0, None))[None, :]


def build_field(
    lo: np.ndarray,
    hi: np.ndarray,
    observed: np.ndarray,
    *,
    sensor_noise: float,
    shape_noise: float,
    length_scale: float,
) -> ShapeField:
    """The shape field over the box ``[lo, hi]`` given the observed points.

    Parameters
    ----------
    lo, hi : (3,) float64
        Box of the SDF grid (m).
    observed : (P, 3) float64
        Surface points the camera saw (may be empty: all unobserved).
    sensor_noise, shape_noise, length_scale : float
        ``sn``, ``su``, ``l`` of the module docstring (m).

    Returns
    -------
    ShapeField
    """
    ext = np.asarray(hi, float) - np.asarray(lo, float)
    cell = 0.5 * length_scale
    while np.prod(np.floor(ext / cell) + 2) > MAX_NODES:
        cell *= 1.25
    dims = (np.floor(ext / cell) + 2).astype(int)
    origin = np.asarray(lo, float)
    factors = tuple(_factor(int(n), cell, length_scale) for n in dims)
    nodes = origin + cell * np.indices(dims).reshape(3, -1).T
    if observed.shape[0]:
        d, _ = cKDTree(observed).query(nodes)
    else:
        d = np.full(nodes.shape[0], np.inf)
    w = 1.0 - np.exp(-0.5 * (d / length_scale) ** 2)
    var = sensor_noise**2 + (shape_noise**2 - sensor_noise**2) * w
    std = np.sqrt(var).reshape(tuple(dims))
    return ShapeField(
        origin=origin, cell=float(cell), factors=factors, std=std, length_scale=float(length_scale)
    )
