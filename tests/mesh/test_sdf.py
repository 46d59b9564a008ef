"""The signed-distance grid against closed forms, and its sign on open scans."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mabgrasp.mesh.loading import load_mesh
from mabgrasp.mesh.sdf import build_sdf

from .solids import box, box_sdf, cylinder, cylinder_sdf, sphere

GRID = 64


def _inner_points(sdf, n, seed):
    """Random points inside the grid's box (lookups clamp beyond it)."""
    lo = sdf.origin
    hi = sdf.origin + sdf.cell * (np.asarray(sdf.shape) - 1)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))


@pytest.mark.parametrize("solid", ["box", "sphere", "cylinder"])
def test_sdf_matches_closed_form(solid):
    """Trilinear SDF within 0.4 cells of the closed form near the surface (the
    box's edges put kinks inside cells) and within one cell anywhere
    (interpolation across the medial axis's kinks); the sign is right
    wherever |d| > half a cell."""
    if solid == "box":
        m, truth = box((0.04, 0.06, 0.03)), lambda p: box_sdf(p, np.array([0.02, 0.03, 0.015]))
    elif solid == "sphere":
        m, truth = sphere(0.03, 5), lambda p: np.linalg.norm(p, axis=1) - 0.03
    else:
        m, truth = cylinder(0.02, 0.08), lambda p: cylinder_sdf(p, 0.02, 0.04)
    sdf = build_sdf(m.vertices, m.faces, grid=GRID, padding=5)
    p = _inner_points(sdf, 20000, 1)
    d, t = sdf(p), truth(p)
    err = np.abs(d - t) / sdf.cell
    near = np.abs(t) < 3 * sdf.cell
    assert err[near].max() < 0.4, err[near].max()
    assert err.max() < 1.0, err.max()
    far = np.abs(t) > 0.5 * sdf.cell
    assert (np.sign(d[far]) == np.sign(t[far])).all()


def test_sdf_gradient_is_the_normal_on_a_sphere():
    m = sphere(0.03, 5)
    sdf = build_sdf(m.vertices, m.faces, grid=GRID)
    rng = np.random.default_rng(2)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    g = sdf.gradient(0.03 * u)
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    # Within 3 degrees of radial.
    assert np.min(np.sum(g * u, axis=1)) > np.cos(np.radians(3.0))


def test_sign_ignores_face_orientation():
    """Parity votes do not read the winding: inverted faces give the same SDF
    (to rounding: the barycentric sums run in another order)."""
    m = box()
    a = build_sdf(m.vertices, m.faces, grid=32)
    b = build_sdf(m.vertices, m.faces[:, ::-1], grid=32)
    np.testing.assert_allclose(a.values, b.values, atol=1e-7)
    assert (a.values < 0).sum() > 1000


def _parity(tri: np.ndarray, points: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Crossings of the rays ``points + s * direction`` (s > 0) with the
    triangles, by Moller-Trumbore (written here, independent of mabgrasp)."""
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    pv = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    ok = np.abs(det) > 1e-15
    e1, e2, pv, det, t0 = e1[ok], e2[ok], pv[ok], det[ok], tri[ok, 0]
    out = np.empty(points.shape[0], dtype=np.int64)
    for i, p in enumerate(points):
        tv = p - t0
        u = np.einsum("ij,ij->i", tv, pv) / det
        qv = np.cross(tv, e1)
        v = (qv @ direction) / det
        s = np.einsum("ij,ij->i", e2, qv) / det
        out[i] = np.count_nonzero((u >= 0) & (v >= 0) & (u + v <= 1) & (s > 0))
    return out


OPEN_SCANS = ["clear_box_2", "correction_fluid", "doraemon_bowl", "pen_container_1", "suger_1"]


@pytest.mark.parametrize("name", OPEN_SCANS)
def test_sign_on_non_watertight_scans(name, ocrtoc_dir):
    """Points that rays in seven random directions all cross an odd number of
    times are known inside; all even, known outside. The SDF reads every one
    of them so, except within half a cell of the surface (where a wall thinner
    than a cell, as the bowl's, reads as a thin positive gap between nodes:
    resolution, not sign; the measured ones are within 0.2 cells)."""
    path = ocrtoc_dir / f"{name}.ply"
    if not path.exists():
        pytest.skip(f"{path} not found")
    assert not trimesh.load(str(path), force="mesh").is_watertight
    m = load_mesh(path)
    sdf = build_sdf(m.vertices, m.faces, grid=64)
    rng = np.random.default_rng(3)
    lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
    pts = rng.uniform(lo, hi, size=(250, 3))
    dirs = rng.normal(size=(7, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    tri = m.vertices[m.faces]
    odd = np.stack([_parity(tri, pts, d) % 2 for d in dirs])
    inside, outside = odd.all(axis=0), (odd == 0).all(axis=0)
    d = sdf(pts)
    assert inside.sum() >= 10, inside.sum()
    clear = np.abs(d) > 0.5 * sdf.cell
    assert (d[inside & clear] < 0).all(), d[inside & clear].max()
    assert (d[outside & clear] > 0).all(), d[outside & clear].min()
    assert (inside & clear).sum() >= 1  # the bowl's wall leaves few beyond half a cell
