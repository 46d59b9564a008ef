"""An embedding of 3D parallel-jaw grasps for the correlated policies' kernel.

Dex-Net 1.0 (Mahler et al., ICRA 2016, Sec. V) correlates grasps close in
centre and axis. The planar kernel (:mod:`mabgrasp.bandits.similarity`) is the
squared-exponential kernel of an embedding in which the axis angle is doubled,
so an axis and its reverse coincide. In 3D the same role is played by the
outer product ``a a^T``: ``|a a^T - b b^T|_F^2 = 2 sin^2(theta)`` for unit axes at
angle ``theta``, and ``a`` and ``-a`` map to one point. With the approach ``p``
(a proper direction: it is the same for ``a`` and ``-a``),

    k(i, j) = exp(-|c_i - c_j|^2 / (2 l_c^2) - sin^2(theta_ij) / (2 l_a^2)
                  - |p_i - p_j|^2 / (2 l_p^2))

is the plain squared-exponential kernel ``exp(-|e_i - e_j|^2 / 2)`` of

    e = (c / l_c, u(a) / (sqrt(2) l_a), p / l_p),
    u(a) = (a_x^2, a_y^2, a_z^2, sqrt(2) a_x a_y, sqrt(2) a_x a_z, sqrt(2) a_y a_z),

so it is positive semi-definite, 1 on the diagonal, and ``sin(theta) ~ theta``
makes ``l_a`` an angle in radians for small differences (``|p_i - p_j| ~ phi``
likewise for ``l_p``). The bandits' neighbour lists can be built on ``e``.
"""

from __future__ import annotations

import numpy as np

from mabgrasp.bandits.similarity import NeighbourLists
from mabgrasp.errors import ConfigError, check_positive

__all__ = ["embedding_lists", "grasp_embedding"]


def grasp_embedding(
    centers: np.ndarray,
    axes: np.ndarray,
    approaches: np.ndarray,
    *,
    l_center: float = 0.01,
    l_axis: float = 0.2,
    l_approach: float = 0.5,
) -> np.ndarray:
    """The 12-D embedding ``e`` of the module docstring.

    Parameters
    ----------
    centers : (K, 3) float
        Grasp centres (m).
    axes, approaches : (K, 3) float
        Unit closing axes (either sign) and unit approach directions.
    l_center : float
        Centre length scale (m).
    l_axis, l_approach : float
        Axis and approach length scales (rad, for small angles).

    Returns
    -------
    (K, 12) float64
    """
    for name, v in (("l_center", l_center), ("l_axis", l_axis), ("l_approach", l_approach)):
        check_positive(name, v)
    c = np.asarray(centers, dtype=np.float64)
    a = np.asarray(axes, dtype=np.float64)
    p = np.asarray(approaches, dtype=np.float64)
    r2 = np.sqrt(2.0)
    u = np.stack(
        [
            a[:, 0] ** 2,
            a[:, 1] ** 2,
            a[:, 2] ** 2,
            r2 * a[:, 0] * a[:, 1],
            r2 * a[:, 0] * a[:, 2],
            r2 * a[:, 1] * a[:, 2],
        ],
        axis=1,
    )
    return np.hstack([c / l_center, u / (r2 * l_axis), p / l_approach])


def embedding_lists(e: np.ndarray, tol: float = 0.01) -> NeighbourLists:
    """Neighbour lists of the kernel ``k(i, j) = exp(-|e_i - e_j|^2 / 2)``, pairs
    with ``k >= tol`` only, each arm first in its own row (weight 1).

    Pairs are found by a k-d tree within radius ``sqrt(-2 ln tol)``, so the
    cost grows with ``K`` times the mean neighbour count, never ``K^2``.

    Parameters
    ----------
    e : (K, D) float
        Embedded grasps (:func:`grasp_embedding`).
    tol : float
        Cut-off in (0, 1).

    Returns
    -------
    NeighbourLists
    """
    from scipy.spatial import cKDTree

    e = np.ascontiguousarray(e, dtype=np.float64)
    if e.ndim != 2 or e.shape[0] < 1 or not np.isfinite(e).all():
        raise ConfigError(f"the embedding must be a finite (K, D) array, got {e.shape}")
    if not 0.0 < tol < 1.0:
        raise ConfigError(f"tol must be in (0, 1), got {tol!r}")
    k = e.shape[0]
    pairs = cKDTree(e).query_pairs(np.sqrt(-2.0 * np.log(tol)), output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.int64)
    j = np.concatenate([pairs[:, 1], pairs[:, 0]]).astype(np.int64)
    w = np.exp(-0.5 * np.sum((e[i] - e[j]) ** 2, axis=1))
    keep = w >= tol
    i, j, w = i[keep], j[keep], w[keep]
    # Rows in arm order, each row's own arm first, then neighbours by index.
    rows = np.concatenate([np.arange(k), i])
    cols = np.concatenate([np.arange(k), j])
    wts = np.concatenate([np.ones(k), w])
    own = np.concatenate([np.zeros(k, np.int64), np.ones(i.size, np.int64)])
    order = np.lexsort((cols, own, rows))
    indptr = np.zeros(k + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=k), out=indptr[1:])
    return NeighbourLists(
        indptr=indptr,
        indices=cols[order].astype(np.int32),
        weights=wts[order].astype(np.float32),
        tol=float(tol),
    )
