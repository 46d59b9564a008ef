"""Candidate grasps by antipodal sampling on the mesh surface.

As Dex-Net's ``AntipodalGraspSampler`` (Mahler et al., ICRA 2016; BerkeleyAutomation/dex-net): a
point on the surface (area-weighted), a closing direction drawn inside its
friction cone (half-angle ``atan(candidate_mu)``, pointing into the object), the
opposite contact where that line leaves the object (marched in the SDF), kept
if the width fits the gripper. Each such axis is tried with ``n_approaches``
approach directions around it, evenly spaced from a random phase; an
(axis, approach) pair is a candidate if, on the mean shape, the gripper closes
without collision and both contacts are inside the cones (Nguyen's reading at
``candidate_mu``). Every draw is from one Generator of the seed, so the same
seed gives the same candidates.
"""

#: numba cache salt: 06533584420c700a (tools/numba_salt.py)
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from mabgrasp.errors import MeshError
from mabgrasp.mesh.closure import fc_nguyen
from mabgrasp.mesh.jaws import MIN_STEP, Surface, close_jaws, field_at, field_grad
from mabgrasp.rng import TAG_CANDIDATES, generator

__all__ = ["Candidates", "grasp_geometry", "mean_surface", "sample_candidates"]

#: Counter that keeps these Generators apart from the planar candidates'.
_MESH_COUNTER = 3


@dataclass(frozen=True)
class Candidates:
    """``K`` grasps on the mean shape, in the mesh frame (metres).

    Attributes
    ----------
    centers, axes, approaches : (K, 3) float64
        Grasp centres, unit closing axes (from contact 1 to contact 2) and
        unit approach directions (perpendicular to the axes).
    contacts : (K, 2, 3) float64
        Where the jaws touch the mean shape.
    normals : (K, 2, 3) float64
        Inward unit surface normals there.
    """

    centers: np.ndarray = field(repr=False)
    axes: np.ndarray = field(repr=False)
    approaches: np.ndarray = field(repr=False)
    contacts: np.ndarray = field(repr=False)
    normals: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return int(self.centers.shape[0])

    @property
    def widths(self) -> np.ndarray:
        """(K,) contact distances (m)."""
        return np.linalg.norm(self.contacts[:, 1] - self.contacts[:, 0], axis=1)


def mean_surface(sdf) -> Surface:
    """The :class:`~mabgrasp.mesh.jaws.Surface` of an SDF grid with no perturbation."""
    hi = sdf.origin + sdf.cell * (np.asarray(sdf.shape, float) - 1.0)
    return Surface(
        sdf.values,
        np.asarray(sdf.origin, float),
        float(sdf.cell),
        1.0 / float(sdf.cell),
        hi,
        False,
        np.zeros((2, 2, 2), np.float32),
        np.zeros(3),
        1.0,
    )


@numba.njit(cache=True)
def _exit_distance(g, p, v, limit):
    """Distance from surface point ``p`` along ``v`` (into the object) to where
    the line leaves it again, or -1 if it does not within ``limit``."""
    floor = MIN_STEP * g.cell
    s = 0.5 * g.cell
    prev = field_at(g, p[0] + s * v[0], p[1] + s * v[1], p[2] + s * v[2])
    if prev >= 0.0:
        return -1.0
    while s < limit:
        s2 = s + max(-prev, floor)
        d = field_at(g, p[0] + s2 * v[0], p[1] + s2 * v[1], p[2] + s2 * v[2])
        if d >= 0.0:
            return s + (s2 - s) * prev / (prev - d)
        s, prev = s2, d
    return -1.0


@numba.njit(cache=True)
def _cross(a, b):
    """``a x b`` of two 3-vectors (numba's ``np.cross`` is general, with
    broadcasting and its error messages, and costs ~2.5 s of the first compile)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


@numba.njit(cache=True)
def _try_axes(g, grip, pts, u, mu, n_appr, phases, out_c, out_a, out_b, out_geo):
    """Antipodal axes from ``pts`` ((N, 3)) with cone draws ``u`` ((N, 2)
    uniforms); writes up to ``N * n_appr`` candidates, returns how many."""
    half, min_w = grip[0], grip[1]
    cone = math.atan(mu)
    geo = np.empty(12)
    count = 0
    for e in range(pts.shape[0]):
        p = pts[e]
        nx, ny, nz = field_grad(g, p[0], p[1], p[2])
        n_in = np.array([-nx, -ny, -nz])
        if nx == 0.0 and ny == 0.0 and nz == 0.0:
            continue
        # A direction in the inward cone: polar angle sqrt-uniform in [0, cone]
        # (uniform over the cone's cap for small angles), azimuth uniform.
        e1 = np.zeros(3)
        e1[np.argmin(np.abs(n_in))] = 1.0
        t1 = _cross(n_in, e1)
        t1 /= np.linalg.norm(t1)
        t2 = _cross(n_in, t1)
        th = cone * math.sqrt(u[e, 0])
        ph = 2.0 * math.pi * u[e, 1]
        v = math.cos(th) * n_in + math.sin(th) * (math.cos(ph) * t1 + math.sin(ph) * t2)
        s = _exit_distance(g, p, v, 2.0 * half)
        if s < min_w or s > 2.0 * half - 2.0 * g.cell:
            continue
        c = p + 0.5 * s * v
        e1[:] = 0.0
        e1[np.argmin(np.abs(v))] = 1.0
        w1 = _cross(v, e1)
        w1 /= np.linalg.norm(w1)
        w2 = _cross(v, w1)
        for r in range(n_appr):
            ang = phases[e] + 2.0 * math.pi * r / n_appr
            b = math.cos(ang) * w1 + math.sin(ang) * w2
            if close_jaws(g, grip, c[0], c[1], c[2], v[0], v[1], v[2], b[0], b[1], b[2], geo) != 0:
                continue
            if not fc_nguyen(geo[0:3], geo[6:9], geo[3:6], geo[9:12], mu):
                continue
            # Element by element: a row assignment compiles numba's broadcast
            # check and its error message (~2.5 s of the first compile).
            for q in range(3):
                out_c[count, q] = c[q]
                out_a[count, q] = v[q]
                out_b[count, q] = b[q]
            for q in range(12):
                out_geo[count, q] = geo[q]
            count += 1
    return count


@numba.njit(cache=True)
def _geometry(g, grip, c, a, b, out):
    status = np.empty(c.shape[0], np.int64)
    for e in range(c.shape[0]):
        status[e] = close_jaws(
            g,
            grip,
            c[e, 0],
            c[e, 1],
            c[e, 2],
            a[e, 0],
            a[e, 1],
            a[e, 2],
            b[e, 0],
            b[e, 1],
            b[e, 2],
            out[e],
        )
    return status


def grasp_geometry(
    sdf, grip: np.ndarray, centers: np.ndarray, axes: np.ndarray, approaches: np.ndarray
) -> np.ndarray:
    """Contacts and inward normals of grasps on the mean shape.

    Parameters
    ----------
    sdf : SdfGrid
    grip : (7,) float64
    centers, axes, approaches : (K, 3) float64

    Returns
    -------
    (K, 12) float64
        ``x1, x2, n1, n2``; zeros where the jaws do not close without collision.
    """
    out = np.zeros((centers.shape[0], 12))
    status = _geometry(
        mean_surface(sdf),
        grip,
        np.ascontiguousarray(centers),
        np.ascontiguousarray(axes),
        np.ascontiguousarray(approaches),
        out,
    )
    out[status != 0] = 0.0
    return out


def sample_candidates(
    mesh,
    sdf,
    grip: np.ndarray,
    *,
    n_grasps: int,
    n_approaches: int,
    mu: float,
    seed: int,
    max_rounds: int = 40,
) -> Candidates:
    """``n_grasps`` antipodal candidates (fewer only if the sampler runs dry).

    Parameters
    ----------
    mesh : Mesh
        The object (metres).
    sdf : SdfGrid
        Its mean signed distance.
    grip : (7,) float64
        Gripper figures as :func:`mabgrasp.mesh.jaws.close_jaws` takes them.
    n_grasps, n_approaches : int
    mu : float
        Friction coefficient of the sampling cones and the antipodal check.
    seed : int
    max_rounds : int
        Rounds of ``2 * n_grasps`` surface points before giving up.

    Returns
    -------
    Candidates

    Raises
    ------
    MeshError
        No grasp fits the gripper anywhere on the object.
    """
    rng = generator(seed, TAG_CANDIDATES, _MESH_COUNTER)
    g = mean_surface(sdf)
    tri = mesh.vertices[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    prob = area / area.sum()
    parts: list[tuple[np.ndarray, ...]] = []
    have = 0
    per_round = max(64, 2 * n_grasps // max(1, n_approaches) + 16)
    for _ in range(max_rounds):
        f = rng.choice(len(prob), size=per_round, p=prob)
        r = rng.random((per_round, 2))
        flip = r.sum(axis=1) > 1.0
        r[flip] = 1.0 - r[flip]  # uniform on the triangle by folding the square
        t = tri[f]
        pts = t[:, 0] + r[:, :1] * (t[:, 1] - t[:, 0]) + r[:, 1:] * (t[:, 2] - t[:, 0])
        u = rng.random((per_round, 2))
        phases = rng.random(per_round) * 2.0 * np.pi
        cap = per_round * n_approaches
        oc, oa, ob = np.empty((cap, 3)), np.empty((cap, 3)), np.empty((cap, 3))
        og = np.empty((cap, 12))
        n = _try_axes(
            g,
            grip,
            np.ascontiguousarray(pts),
            u,
            float(mu),
            int(n_approaches),
            phases,
            oc,
            oa,
            ob,
            og,
        )
        parts.append((oc[:n], oa[:n], ob[:n], og[:n]))
        have += n
        if have >= n_grasps:
            break
    if have == 0:
        raise MeshError(
            f"{mesh.name}: no candidate grasp: the object is larger than the gripper's "
            f"{2 * grip[0] * 1000:.0f} mm opening everywhere (or thinner than its "
            f"{grip[1] * 1000:.1f} mm minimum width, or every approach collides)"
        )
    c, a, b, geo = (np.concatenate([p[i] for p in parts])[:n_grasps] for i in range(4))
    return Candidates(
        centers=c,
        axes=a,
        approaches=b,
        contacts=geo[:, :6].reshape(-1, 2, 3).copy(),
        normals=geo[:, 6:].reshape(-1, 2, 3).copy(),
    )
