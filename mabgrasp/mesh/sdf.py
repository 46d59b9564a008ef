"""A padded signed-distance grid of a triangle mesh, with trilinear lookups.

Distances are exact point-to-triangle distances (Ericson, *Real-Time Collision
Detection*, 2005, Sec. 5.1.5) in a band of ``BAND`` cells around every
triangle. Beyond the band, each node first takes the exact distance to the
triangle closest to its nearest band node (scipy's exact Euclidean distance
transform finds that node), then two raster sweeps pass closest triangles
between neighbours, as Bridson's ``makelevelset3`` does with eight. Measured
errors are in ``_OCTANTS``' comment; every distance is that of some triangle,
so it can only overestimate, by at most ~0.15 cells off the band.

The sign comes from ray-parity voting (:mod:`mabgrasp.mesh.sign`: six votes
per node, two along each axis, robust to holes and to inverted windings such
as ``spray.obj``'s, whose volume is negative).
``experiments/bench_mesh.py`` measures the sign on the five non-watertight
OCRTOC scans against random points on which seven random rays agree: with 300
points a mesh the six votes read every one right (with 150, all but one of 27
inside ``clear_box_2``, 924 open edges), where the z axis alone reads 20% of
``clear_box_2``'s inside points right and Open3D's ray parity 91% of its
outside ones.
"""

#: numba cache salt: 38a2d8797c78033e (tools/numba_salt.py)
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import ndimage

from mabgrasp.errors import ConfigError
from mabgrasp.mesh.sign import parity_inside

__all__ = ["SdfGrid", "build_sdf", "grid_layout", "sdf_at", "sdf_gradient"]

#: Sweep directions after the EDT guess. Measured on an r = 30 mm sphere and an
#: r = 20 mm cylinder at 100 nodes a side, the worst node error (cells) is
#: 0.37 / 0.97 with no sweep, 0.14 / 0.12 with these two, 0.06 / 0.10 with all
#: eight octants (Bridson's), which cost four times as much.
_OCTANTS = [(1, 1, 1), (-1, -1, -1)]

#: Peak bytes per node while building: distances (8), closest triangles (8),
#: the EDT's index arrays (3 x 8), its mask and the votes (2), float32 values (4),
#: rounded up.
BYTES_PER_NODE = 56

#: Largest grid built (about 4.5 GiB at the peak).
MAX_NODES = 80_000_000

#: Half-width (cells) of the band of exact distances around each triangle.
BAND = 2.0


@dataclass(frozen=True)
class SdfGrid:
    """A signed distance on a regular grid: negative inside, metres.

    Attributes
    ----------
    values : (nx, ny, nz) float32
        ``values[i, j, k]`` is the signed distance at ``origin + cell * (i, j, k)``.
    origin : (3,) float64
        Position of node ``(0, 0, 0)`` (m).
    cell : float
        Node spacing (m).
    """

    values: np.ndarray = field(repr=False)
    origin: np.ndarray
    cell: float

    def __post_init__(self) -> None:
        if self.values.ndim != 3 or min(self.values.shape) < 2:
            raise ConfigError(
                f"an SDF grid must be 3D with >= 2 nodes a side, got {self.values.shape}"
            )
        if not self.cell > 0:
            raise ConfigError(f"cell must be > 0, got {self.cell!r}")

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.values.shape)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Trilinear signed distance at ``points`` ((n, 3) m) -> (n,) m."""
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        return _sdf_many(self.values, self.origin, self.cell, p)

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """Gradient of the trilinear interpolant at ``points`` ((n, 3) m) -> (n, 3)."""
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty_like(p)
        for i in range(p.shape[0]):
            out[i] = sdf_gradient(self.values, self.origin, self.cell, p[i])
        return out


def grid_layout(lo: np.ndarray, hi: np.ndarray, grid: int, padding: int):
    """Origin, cell and node counts of a grid around the box ``[lo, hi]``.

    The longest side spans ``grid - 1 - 2 * padding`` cells, the others as many
    as they need (the grid is not cubic: a long thin object would waste most
    nodes of a cube), and every side has ``padding`` cells beyond the box.

    Returns
    -------
    origin : (3,) float64
    cell : float
    dims : (3,) int64
    """
    ext = np.asarray(hi, float) - np.asarray(lo, float)
    inner = grid - 1 - 2 * padding
    if inner < 2:
        raise ConfigError(f"grid {grid} leaves no room inside {padding} cells of padding")
    cell = float(ext.max()) / inner
    span = np.maximum(np.ceil(ext / cell - 1e-9).astype(np.int64), 1)
    dims = span + 1 + 2 * padding
    # Centre the box in its nodes so the padding is the same on both sides.
    origin = np.asarray(lo, float) - (padding + 0.5 * (span - ext / cell)) * cell
    return origin, cell, dims


def build_sdf(
    vertices: np.ndarray, faces: np.ndarray, grid: int = 100, padding: int = 5
) -> SdfGrid:
    """The signed-distance grid of a triangle mesh.

    Parameters
    ----------
    vertices : (V, 3) float64
        Vertex positions (m).
    faces : (F, 3) int64
        Triangles as vertex indices; any orientation, holes allowed.
    grid : int
        Nodes along the longest side (Dex-Net 1.0: 100, with 5 cells of padding).
    padding : int
        Cells beyond the mesh's bounding box on every side.

    Returns
    -------
    SdfGrid
    """
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    origin, cell, dims = grid_layout(v.min(axis=0), v.max(axis=0), grid, padding)
    nodes = int(np.prod(dims))
    if nodes > MAX_NODES:
        raise ConfigError(
            f"mesh.grid {grid} makes {nodes:,} SDF nodes, "
            f"~{nodes * BYTES_PER_NODE / 2**30:.1f} GiB to build (limit {MAX_NODES:,} nodes); "
            "use a smaller grid"
        )
    tri = np.ascontiguousarray(v[f])  # (F, 3, 3)
    g = (tri - origin) / cell  # triangles in grid units
    dist = np.full(tuple(dims), np.inf)
    closest = np.full(tuple(dims), -1, dtype=np.int64)
    _band(g, dist, closest, BAND)
    # Only nodes within BAND of their closest triangle are exact: a node in a
    # triangle's padded box but farther away may be nearer a triangle whose box
    # misses it.
    in_band = dist <= BAND
    # Nearest band node of every node (exact EDT), then the exact distance to
    # that node's closest triangle.
    idx = ndimage.distance_transform_edt(~in_band, return_distances=False, return_indices=True)
    _propagate(g, dist, closest, idx, BAND)
    # Raster sweeps carry closest triangles between neighbours, fixing the EDT
    # guess where the nearest band node's triangle is not the node's own.
    for si, sj, sk in _OCTANTS:
        _sweep(g, dist, closest, in_band, si, sj, sk)
    inside = parity_inside(g, dims)
    values = (np.where(inside, -dist, dist) * cell).astype(np.float32)
    return SdfGrid(values=values, origin=origin, cell=cell)


@numba.njit(cache=True)
def _closest_sq(px, py, pz, t):
    """Squared distance from ``p`` to triangle ``t`` ((3, 3)), Ericson's regions."""
    ax, ay, az = t[0, 0], t[0, 1], t[0, 2]
    abx, aby, abz = t[1, 0] - ax, t[1, 1] - ay, t[1, 2] - az
    acx, acy, acz = t[2, 0] - ax, t[2, 1] - ay, t[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return apx * apx + apy * apy + apz * apz
    bpx, bpy, bpz = px - t[1, 0], py - t[1, 1], pz - t[1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bpx * bpx + bpy * bpy + bpz * bpz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        s = d1 / (d1 - d3)
        qx, qy, qz = apx - s * abx, apy - s * aby, apz - s * abz
        return qx * qx + qy * qy + qz * qz
    cpx, cpy, cpz = px - t[2, 0], py - t[2, 1], pz - t[2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cpx * cpx + cpy * cpy + cpz * cpz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        s = d2 / (d2 - d6)
        qx, qy, qz = apx - s * acx, apy - s * acy, apz - s * acz
        return qx * qx + qy * qy + qz * qz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        s = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qx = bpx - s * (t[2, 0] - t[1, 0])
        qy = bpy - s * (t[2, 1] - t[1, 1])
        qz = bpz - s * (t[2, 2] - t[1, 2])
        return qx * qx + qy * qy + qz * qz
    den = 1.0 / (va + vb + vc)
    s = vb * den
    w = vc * den
    qx = apx - s * abx - w * acx
    qy = apy - s * aby - w * acy
    qz = apz - s * abz - w * acz
    return qx * qx + qy * qy + qz * qz


@numba.njit(cache=True)
def _band(g, dist, closest, band):
    nx, ny, nz = dist.shape
    for f in range(g.shape[0]):
        t = g[f]
        lo = np.empty(3, np.int64)
        hi = np.empty(3, np.int64)
        for a in range(3):
            mn = min(t[0, a], t[1, a], t[2, a]) - band
            mx = max(t[0, a], t[1, a], t[2, a]) + band
            lo[a] = max(int(math.ceil(mn)), 0)
            hi[a] = min(int(math.floor(mx)), dist.shape[a] - 1)
        for i in range(lo[0], hi[0] + 1):
            for j in range(lo[1], hi[1] + 1):
                for k in range(lo[2], hi[2] + 1):
                    d = math.sqrt(_closest_sq(float(i), float(j), float(k), t))
                    if d < dist[i, j, k]:
                        dist[i, j, k] = d
                        closest[i, j, k] = f
    return nx * ny * nz


@numba.njit(cache=True)
def _propagate(g, dist, closest, idx, band):
    nx, ny, nz = dist.shape
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                if dist[i, j, k] > band:
                    f = closest[idx[0, i, j, k], idx[1, i, j, k], idx[2, i, j, k]]
                    d = math.sqrt(_closest_sq(float(i), float(j), float(k), g[f]))
                    if d < dist[i, j, k]:
                        dist[i, j, k] = d
                        closest[i, j, k] = f


@numba.njit(cache=True)
def _sweep(g, dist, closest, frozen, si, sj, sk):
    """One raster sweep (direction ``si, sj, sk``, each +1 or -1): each node not
    in the band tries the closest triangles of its three upstream neighbours."""
    nx, ny, nz = dist.shape
    i0 = 0 if si > 0 else nx - 1
    j0 = 0 if sj > 0 else ny - 1
    k0 = 0 if sk > 0 else nz - 1
    for a in range(nx):
        i = i0 + si * a
        for b in range(ny):
            j = j0 + sj * b
            for c in range(nz):
                k = k0 + sk * c
                if frozen[i, j, k]:
                    continue
                for n in range(3):
                    ii, jj, kk = i, j, k
                    if n == 0:
                        ii -= si
                    elif n == 1:
                        jj -= sj
                    else:
                        kk -= sk
                    if ii < 0 or jj < 0 or kk < 0 or ii >= nx or jj >= ny or kk >= nz:
                        continue
                    f = closest[ii, jj, kk]
                    if f == closest[i, j, k]:
                        continue
                    d = math.sqrt(_closest_sq(float(i), float(j), float(k), g[f]))
                    if d < dist[i, j, k]:
                        dist[i, j, k] = d
                        closest[i, j, k] = f


@numba.njit(cache=True)
def sdf_at(values, origin, cell, p):
    """Trilinear signed distance at point ``p`` ((3,) m); clamped to the grid."""
    nx, ny, nz = values.shape
    x = (p[0] - origin[0]) / cell
    y = (p[1] - origin[1]) / cell
    z = (p[2] - origin[2]) / cell
    x = min(max(x, 0.0), nx - 1.000001)
    y = min(max(y, 0.0), ny - 1.000001)
    z = min(max(z, 0.0), nz - 1.000001)
    i, j, k = int(x), int(y), int(z)
    fx, fy, fz = x - i, y - j, z - k
    c00 = values[i, j, k] * (1 - fx) + values[i + 1, j, k] * fx
    c10 = values[i, j + 1, k] * (1 - fx) + values[i + 1, j + 1, k] * fx
    c01 = values[i, j, k + 1] * (1 - fx) + values[i + 1, j, k + 1] * fx
    c11 = values[i, j + 1, k + 1] * (1 - fx) + values[i + 1, j + 1, k + 1] * fx
    c0 = c00 * (1 - fy) + c10 * fy
    c1 = c01 * (1 - fy) + c11 * fy
    return c0 * (1 - fz) + c1 * fz


@numba.njit(cache=True)
def sdf_gradient(values, origin, cell, p):
    """Gradient (1/1, unitless) of the trilinear interpolant at ``p`` ((3,) m)."""
    nx, ny, nz = values.shape
    x = min(max((p[0] - origin[0]) / cell, 0.0), nx - 1.000001)
    y = min(max((p[1] - origin[1]) / cell, 0.0), ny - 1.000001)
    z = min(max((p[2] - origin[2]) / cell, 0.0), nz - 1.000001)
    i, j, k = int(x), int(y), int(z)
    fx, fy, fz = x - i, y - j, z - k
    out = np.zeros(3)
    for di in range(2):
        wx = fx if di else 1 - fx
        sx = 1.0 if di else -1.0
        for dj in range(2):
            wy = fy if dj else 1 - fy
            sy = 1.0 if dj else -1.0
            for dk in range(2):
                wz = fz if dk else 1 - fz
                sz = 1.0 if dk else -1.0
                v = values[i + di, j + dj, k + dk]
                out[0] += sx * wy * wz * v
                out[1] += wx * sy * wz * v
                out[2] += wx * wy * sz * v
    return out / cell


@numba.njit(cache=True)
def _sdf_many(values, origin, cell, pts):
    out = np.empty(pts.shape[0])
    for n in range(pts.shape[0]):
        out[n] = sdf_at(values, origin, cell, pts[n])
    return out
