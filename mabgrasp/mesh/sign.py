"""The inside of a triangle mesh by ray-parity voting on a grid.

Along each grid axis, every column of nodes is crossed by the mesh at known
heights; a node's parity below and above it are two votes, so three axes give
six. On a closed mesh all six agree. A column through a hole in a scan has an
odd number of crossings and splits its two votes one-one, so a node is misread
only if all three of its columns pass through holes (then the tie is read as
outside). Parity ignores face orientation, so inverted or mixed windings read
right too, which a winding number would not. The signed-distance grid
(:mod:`mabgrasp.mesh.sdf`) takes its sign from :func:`parity_inside`; the
measured accuracy on the non-watertight OCRTOC scans is in that module.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["parity_inside"]


# Rays are nudged off the node lattice by irrational fractions of a cell so that
# they never pass exactly through a vertex or along an edge of a mesh whose
# vertices sit on grid planes (a box built in a test, say).
_NUDGE_U = 1.1e-5 * math.pi
_NUDGE_V = 1.3e-5 * math.e


@numba.njit(cache=True)
def _axis_crossings(g, dims, ax):
    """Crossing heights of every column along axis ``ax`` (CSR: start, heights)."""
    u_ax, v_ax = (ax + 1) % 3, (ax + 2) % 3
    nu, nv = dims[u_ax], dims[v_ax]
    count = np.zeros(nu * nv + 1, np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(nu * nv):
                count[c + 1] += count[c]
            heights = np.empty(count[nu * nv], np.float64)
            fill = count[:-1].copy()
        for f in range(g.shape[0]):
            t = g[f]
            u0, v0 = t[0, u_ax], t[0, v_ax]
            u1, v1 = t[1, u_ax], t[1, v_ax]
            u2, v2 = t[2, u_ax], t[2, v_ax]
            area = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
            if area == 0.0:
                continue
            ilo = max(int(math.ceil(min(u0, u1, u2))), 0)
            ihi = min(int(math.floor(max(u0, u1, u2))), nu - 1)
            jlo = max(int(math.ceil(min(v0, v1, v2))), 0)
            jhi = min(int(math.floor(max(v0, v1, v2))), nv - 1)
            for i in range(ilo, ihi + 1):
                pu = i + _NUDGE_U
                for j in range(jlo, jhi + 1):
                    pv = j + _NUDGE_V
                    w0 = (u1 - pu) * (v2 - pv) - (u2 - pu) * (v1 - pv)
                    w1 = (u2 - pu) * (v0 - pv) - (u0 - pu) * (v2 - pv)
                    w2 = area - w0 - w1
                    if area > 0.0:
                        ok = w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0
                    else:
                        ok = w0 <= 0.0 and w1 <= 0.0 and w2 <= 0.0
                    if not ok:
                        continue
                    c = i * nv + j
                    if pass_ == 0:
                        count[c + 1] += 1
                    else:
                        h = (w0 * t[0, ax] + w1 * t[1, ax] + w2 * t[2, ax]) / area
                        heights[fill[c]] = h
                        fill[c] += 1
    return count, heights


@numba.njit(cache=True)
def _sorted(x):
    """Sorted copy of 1-D ``x`` by insertion (few items; ``np.sort`` compiles 1.5 s)."""
    out = x.copy()
    for i in range(1, out.shape[0]):
        v, k = out[i], i - 1
        while k >= 0 and out[k] > v:
            out[k + 1] = out[k]
            k -= 1
        out[k + 1] = v
    return out


@numba.njit(cache=True)
def _votes_axis(g, dims, ax, votes):
    count, heights = _axis_crossings(g, dims, ax)
    u_ax, v_ax = (ax + 1) % 3, (ax + 2) % 3
    nv = dims[v_ax]
    idx = np.zeros(3, np.int64)
    for c in range(count.shape[0] - 1):
        a, b = count[c], count[c + 1]
        total = b - a
        if total == 0:
            continue
        hs = _sorted(heights[a:b])
        idx[u_ax] = c // nv
        idx[v_ax] = c % nv
        below = 0
        for n in range(dims[ax]):
            while below < total and hs[below] < n:
                below += 1
            idx[ax] = n
            votes[idx[0], idx[1], idx[2]] += (below & 1) + ((total - below) & 1)


@numba.njit(cache=True)
def _parity_votes(g, dims):
    votes = np.zeros((dims[0], dims[1], dims[2]), np.int8)
    for ax in range(3):
        _votes_axis(g, dims, ax, votes)
    return votes


def parity_inside(g: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Nodes that at least four of the six axis-parity votes read as inside.

    Parameters
    ----------
    g : (F, 3, 3) float64
        Triangles in grid coordinates (cells from the grid's origin).
    dims : (3,) int
        Nodes along each axis.

    Returns
    -------
    (dims[0], dims[1], dims[2]) bool
    """
    return _parity_votes(g, np.asarray(dims, dtype=np.int64)) >= 4
