"""Exact checks of the 3D jaw closing (``mabgrasp/mesh/jaws.py``), written for
the mutation driver (issue 26, item 5).

On a cube whose faces lie on grid planes, the sampled distance is linear
near the faces' centres, so the trilinear field, the marches and the contacts
there have closed forms; each outcome code of :func:`close_jaws` is produced
by a placement worked out by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.mesh import jaws

CELL = 0.002
N = 41  # nodes per axis: [-0.04, 0.04]
ORIGIN = np.full(3, -0.04)
HALF_BOX = 0.01  # the cube's half extent, on node planes


def _nodes():
    ax = ORIGIN[0] + CELL * np.arange(N)
    return np.meshgrid(ax, ax, ax, indexing="ij")


def _surface(values, delta=None, f_cell=0.01):
    hi = ORIGIN + CELL * (N - 1)
    if delta is None:
        d, fo, fi, has = np.zeros((2, 2, 2), np.float32), ORIGIN.copy(), 1.0, False
    else:
        d, fo, fi, has = delta.astype(np.float32), ORIGIN.copy(), 1.0 / f_cell, True
    return jaws.Surface(
        values.astype(np.float32), ORIGIN.copy(), CELL, 1.0 / CELL, hi, has, d, fo, fi
    )


def _cube():
    x, y, z = _nodes()
    q = np.stack([np.abs(x), np.abs(y), np.abs(z)]) - HALF_BOX
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=0)
    return outside + np.minimum(q.max(axis=0), 0.0)


def _plane(a, b, c, d):
    x, y, z = _nodes()
    return a * x + b * y + c * z + d


def test_trilinear_field_is_exact_on_a_plane_and_clamps():
    g = _surface(_plane(0.3, -0.5, 0.8, 0.01))
    rng = np.random.default_rng(51)
    for p in rng.uniform(-0.039, 0.039, (30, 3)):
        ref = 0.3 * p[0] - 0.5 * p[1] + 0.8 * p[2] + 0.01
        assert jaws.field_at(g, *p) == pytest.approx(ref, abs=1e-8)
    # Outside the grid the coordinates are clamped to it.
    assert jaws.field_at(g, -0.05, 0.0, 0.0) == pytest.approx(0.3 * -0.04 + 0.01, abs=1e-8)
    assert jaws.field_at(g, 0.0, 0.07, 0.0) == pytest.approx(-0.5 * 0.04 + 0.01, abs=1e-8)
    assert jaws.field_at(g, 0.0, 0.0, 0.06) == pytest.approx(0.8 * 0.04 + 0.01, abs=1e-8)


def test_the_perturbation_field_is_added_on_its_own_grid():
    base = _plane(0.0, 0.0, 1.0, 0.0)
    fx = np.linspace(0, 1, 9)
    gx, gy, gz = np.meshgrid(fx, fx, fx, indexing="ij")
    delta = 1e-3 * (gx - 2.0 * gy + 0.5 * gz)  # linear on a 0.01 m grid from ORIGIN
    g = _surface(base, delta, f_cell=0.01)
    for p in [(0.0, 0.0, 0.0), (0.013, -0.021, 0.007), (-0.03, 0.02, 0.035)]:
        u = (np.array(p) - ORIGIN) / 0.01 / 8.0
        ref = p[2] + 1e-3 * (u[0] - 2 * u[1] + 0.5 * u[2])
        assert jaws.field_at(g, *p) == pytest.approx(ref, abs=1e-8)
    off = _surface(base, None)
    assert jaws.field_at(off, 0.013, -0.021, 0.007) == pytest.approx(0.007, abs=1e-8)


def test_field_grad_is_the_unit_gradient():
    g = _surface(_plane(2.0, -1.0, 2.0, 0.0))
    assert jaws.field_grad(g, 0.01, 0.002, -0.013) == pytest.approx(
        (2 / 3, -1 / 3, 2 / 3), abs=1e-6
    )
    flat = _surface(np.full((N, N, N), 0.5))
    assert jaws.field_grad(flat, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)


def test_march_finds_the_plane_crossing():
    g = _surface(-_plane(1.0, 0.0, 0.0, -0.011))  # inside for x > 0.011
    s = jaws._march(g, -0.03, 0.001, 0.0, 1.0, 0.0, 0.0, 0.06)
    assert s == pytest.approx(0.041, abs=1e-7)
    # Starting inside, or never reaching it within the length: -1.
    assert jaws._march(g, 0.02, 0.0, 0.0, 1.0, 0.0, 0.0, 0.06) == -1.0
    assert jaws._march(g, -0.03, 0.0, 0.0, 1.0, 0.0, 0.0, 0.03) == -1.0
    assert jaws._march(g, -0.03, 0.0, 0.0, -1.0, 0.0, 0.0, 0.06) == -1.0
    # Within TOL cells of the surface (but outside) counts as the contact.
    near = 0.011 - 0.5 * jaws.TOL * CELL
    assert jaws._march(g, near - 0.004, 0.0, 0.0, 1.0, 0.0, 0.0, 0.004) == pytest.approx(
        0.004, abs=1e-12
    )


def test_free_line_sees_the_object_and_the_grids_edge():
    g = _surface(_cube())
    assert not jaws._free_line(g, -0.03, 0.0, 0.0, 1.0, 0.0, 0.0, 0.06)
    assert jaws._free_line(g, -0.03, 0.0, 0.0, 1.0, 0.0, 0.0, 0.019)
    assert not jaws._free_line(g, -0.03, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0205)
    assert jaws._free_line(g, -0.03, 0.02, 0.0, 1.0, 0.0, 0.0, 0.06), "beside the cube"
    # Leaving the grid before reaching anything: free, whatever lies beyond.
    for d in np.eye(3):
        assert jaws._free_line(g, *(0.03 * d), *d, 0.5)
        assert jaws._free_line(g, *(-0.03 * d), *(-d), 0.5)
    # A line that ends inside the object.
    assert not jaws._free_line(g, 0.0, 0.0, -0.03, 0.0, 0.0, 1.0, 0.03)


#: half_open, min_width, pad_width, pad_height, finger_length, reach
GRIP = np.array([0.03, 0.005, 0.01, 0.01, 0.02, 0.1])
A, B = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def _close(g, c, grip=GRIP, a=A, b=B):
    out = np.zeros(12)
    return jaws.close_jaws(g, grip, *c, *a, *b, out), out


def test_close_jaws_on_a_cube_has_closed_form_contacts():
    g = _surface(_cube())
    code, out = _close(g, (0.0, 0.001, 0.0))
    assert code == 0
    np.testing.assert_allclose(out[:3], (-HALF_BOX, 0.001, 0.0), atol=1e-6)
    np.testing.assert_allclose(out[3:6], (HALF_BOX, 0.001, 0.0), atol=1e-6)
    np.testing.assert_allclose(out[6:9], (1.0, 0.0, 0.0), atol=1e-5)
    np.testing.assert_allclose(out[9:], (-1.0, 0.0, 0.0), atol=1e-5)
    # Off centre along the axis: the jaws still meet the faces.
    code, out = _close(g, (0.004, 0.0, 0.002))
    assert code == 0
    np.testing.assert_allclose(out[[0, 3]], (-HALF_BOX, HALF_BOX), atol=1e-6)
    # Along y instead (approach still +z).
    code, out = _close(g, (0.0, 0.0, 0.0), a=(0.0, 1.0, 0.0))
    assert code == 0
    np.testing.assert_allclose(out[[1, 4]], (-HALF_BOX, HALF_BOX), atol=1e-6)
    np.testing.assert_allclose(out[6:9], (0.0, 1.0, 0.0), atol=1e-5)


def test_close_jaws_outcome_codes():
    g = _surface(_cube())
    # A finger in the cube at the open width: x = 0.021 - 0.03 = -0.009.
    assert _close(g, (0.021, 0.0, 0.0))[0] == 1
    assert _close(g, (-0.021, 0.0, 0.0))[0] == 1
    # Closing along y at x = 0.02: the near finger's lines run at x = 0.02 and
    # 0.02 +- pad_width / 2. With a 0.03 m pad one of them (x = 0.005) is in the
    # cube; with 0.01 m none is, and the jaws then meet nothing.
    grip = GRIP.copy()
    grip[2] = 0.03
    assert _close(g, (0.02, 0.035, 0.0), grip=grip, a=(0.0, 1.0, 0.0))[0] == 1
    assert _close(g, (0.02, 0.035, 0.0), a=(0.0, 1.0, 0.0))[0] == 2
    # The palm: its face at z = c - 0.02, lines back along -z through the cube.
    assert _close(g, (0.0, 0.0, 0.025))[0] == 1
    # Approaching from below: the palm face is at z = +0.02, the lines go +z.
    assert _close(g, (0.0, 0.0, 0.0), b=(0.0, 0.0, -1.0))[0] == 0
    assert _close(g, (0.0, 0.0, -0.025), b=(0.0, 0.0, -1.0))[0] == 1
    # The axis passes beside the cube: the jaws meet nothing.
    assert _close(g, (0.0, 0.018, 0.0))[0] == 2
    # Closer than min_width: the contacts are 0.02 apart.
    grip = GRIP.copy()
    grip[1] = 0.021
    assert _close(g, (0.0, 0.0, 0.0), grip=grip)[0] == 3
    grip[1] = 0.019
    assert _close(g, (0.0, 0.0, 0.0), grip=grip)[0] == 0


def test_close_jaws_reads_the_perturbed_surface():
    fx = np.zeros((9, 9, 9))
    g = _surface(_cube(), fx + 0.001)  # the cube shrinks by 1 mm
    code, out = _close(g, (0.0, 0.0, 0.0))
    assert code == 0
    np.testing.assert_allclose(out[[0, 3]], (-HALF_BOX + 0.001, HALF_BOX - 0.001), atol=1e-6)


def test_each_origin_component_is_its_own():
    """A grid whose origin differs per axis: the plane and the grid's edges
    are read with the right component."""
    origin = np.array([-0.04, -0.05, -0.03])
    x, y, z = np.meshgrid(*(origin[i] + CELL * np.arange(N) for i in range(3)), indexing="ij")
    vals = (0.3 * x - 0.5 * y + 0.8 * z + 0.01).astype(np.float32)
    hi = origin + CELL * (N - 1)
    g = jaws.Surface(
        vals,
        origin,
        CELL,
        1.0 / CELL,
        hi,
        False,
        np.zeros((2, 2, 2), np.float32),
        origin.copy(),
        1.0,
    )
    # Inside the grid below y = origin[2] (-0.03), in the object: not free.
    assert jaws.field_at(g, -0.035, -0.045, -0.029) < 0.0
    assert not jaws._free_line(g, -0.035, -0.045, -0.029, 1.0, 0.0, 0.0, 0.001)
    rng = np.random.default_rng(52)
    for p in rng.uniform(origin + 0.001, hi - 0.001, (20, 3)):
        ref = 0.3 * p[0] - 0.5 * p[1] + 0.8 * p[2] + 0.01
        assert jaws.field_at(g, *p) == pytest.approx(ref, abs=1e-8)
    # Lines that start exactly on the grid's lower y face and upper z face, in
    # an object there: on the face is still inside the grid.
    slab = _surface(np.where(_nodes()[1] < -0.03, -1.0, 1.0) * 0.01)
    assert not jaws._free_line(slab, 0.0, ORIGIN[1], 0.0, 0.0, 1.0, 0.0, 0.005)
    top = _surface(np.where(_nodes()[2] > 0.03, -1.0, 1.0) * 0.01)
    assert not jaws._free_line(top, 0.0, 0.0, ORIGIN[2] + CELL * (N - 1), 0.0, 0.0, -1.0, 0.005)


def test_the_finger_tips_and_the_palm_lines_are_checked():
    g = _surface(_cube())
    # Only the finger's tip region (z from c to c + pad_height / 2) meets the
    # cube's bottom face: a collision, though the rest of the finger is clear.
    assert _close(g, (0.021, 0.0, -0.012))[0] == 1
    # Only the palm line behind the finger at c - half a (x = 0.008, from
    # z = c - finger_length = 0.015 down) passes through the cube; that finger
    # (z from 0.040 to 0.015), the other one and the middle line do not.
    assert _close(g, (0.038, 0.0, 0.035))[0] == 1
    # The finger's tip above the cube, its body through the top face: the
    # lines run from the tip back along -b; approach along +z, then along +y.
    assert _close(g, (0.021, 0.0, 0.012))[0] == 1
    assert _close(g, (0.021, 0.012, 0.0), b=(0.0, 1.0, 0.0))[0] == 1
    # The same along y (each component of the lines' starts is used).
    assert _close(g, (0.0, 0.038, 0.035), a=(0.0, 1.0, 0.0))[0] == 1
    assert _close(g, (0.0, -0.038, 0.035), a=(0.0, 1.0, 0.0))[0] == 1


def test_close_jaws_along_a_tilted_axis():
    g = _surface(_cube())
    th = np.radians(20.0)
    a = (np.cos(th), 0.0, np.sin(th))
    b = (-np.sin(th), 0.0, np.cos(th))
    code, out = _close(g, (0.0, 0.0, 0.0), a=a, b=b)
    assert code == 0
    z = HALF_BOX * np.tan(th)
    np.testing.assert_allclose(out[:3], (-HALF_BOX, 0.0, -z), atol=1e-6)
    np.testing.assert_allclose(out[3:6], (HALF_BOX, 0.0, z), atol=1e-6)
    np.testing.assert_allclose(out[6:9], (1.0, 0.0, 0.0), atol=1e-5)
