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


X, Y, Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
O3 = (0.0, 0.0, 0.0)


def _box(g, lo, hi, c=O3, frame=(X, Y, Z)):
    """``_free_box`` of ``[lo, hi]`` (per axis of ``frame``) about ``c``."""
    stack = np.empty((jaws.STACK, 6))
    return jaws._free_box(g, c, *frame, lo[0], hi[0], lo[1], hi[1], lo[2], hi[2], stack)


def test_free_box_sees_the_object_and_the_grids_edge():
    g = _surface(_cube())
    # Clear of the cube's +x face by 1 mm (half a cell), and a box through it.
    assert _box(g, (0.011, -0.005, -0.005), (0.03, 0.005, 0.005))
    assert not _box(g, (0.008, -0.005, -0.005), (0.03, 0.005, 0.005))
    # Only a corner of the box is in the cube (2 mm deep on each axis), as a
    # pad's corner meets an edge: lines through the faces' centres miss it.
    assert not _box(g, (0.008, 0.008, 0.008), (0.03, 0.03, 0.03))
    assert _box(g, (0.011, 0.011, 0.011), (0.03, 0.03, 0.03))
    # A long thin box beside the cube, and one whose far end reaches into it.
    assert _box(g, (-0.035, 0.012, -0.001), (0.035, 0.014, 0.001))
    assert not _box(g, (-0.035, 0.007, -0.001), (0.035, 0.009, 0.001))
    # Outside the grid: free, whatever the clamped field reads there; a box
    # that starts outside and reaches in through the slab is not.
    slab = _surface(np.where(_nodes()[0] < -0.03, -1.0, 1.0) * 0.01)
    assert _box(slab, (-0.09, -0.01, -0.01), (-0.05, 0.01, 0.01))
    assert not _box(slab, (-0.09, -0.01, -0.01), (-0.033, 0.01, 0.01))
    # The box's centre and frame are used: the box above, moved up along z
    # is clear; moved down along z and turned so that its first side runs
    # along z, it reaches into the cube (unturned it would be clear).
    lo, hi = (0.008, -0.005, -0.005), (0.03, 0.005, 0.005)
    assert _box(g, lo, hi, c=(0.0, 0.0, 0.021))
    assert _box(g, lo, hi, c=(0.0, 0.0, -0.02))
    assert not _box(g, lo, hi, c=(0.0, 0.0, -0.02), frame=(Z, X, Y))


def test_a_box_beyond_any_face_of_the_grid_is_free_and_one_touching_it_is_not():
    """For each face of the grid, a slab of object along it (field -0.01 at
    the nodes within 0.01 m of the face, +0.01 elsewhere; the clamped field
    beyond the face reads -0.01). A box 10 mm beyond the face is free; a box
    whose inner side lies on the face (2^-7 m deep, so the side is exactly the
    face) touches the slab there and is not. The face's axis is carried by
    each of the box's three sides in turn (a, e, b)."""
    hi = ORIGIN + CELL * (N - 1)
    nodes = _nodes()
    perms = [(X, Y, Z), (Y, Z, X), (Z, X, Y)]  # side j carries world axis (j + k) % 3
    w = 2.0**-7
    for axis in range(3):
        for side in (-1, 1):
            beyond = nodes[axis] < -0.03 if side < 0 else nodes[axis] > 0.03
            g = _surface(np.where(beyond, -0.01, 0.01))
            c = [0.0, 0.0, 0.0]
            c[axis] = ORIGIN[axis] if side < 0 else hi[axis]
            for j in range(3):
                frame = perms[(axis - j) % 3]
                assert frame[j][axis] == 1.0
                lo, up = [-0.005] * 3, [0.005] * 3
                lo[j], up[j] = (-0.05, -0.01) if side < 0 else (0.01, 0.05)
                assert _box(g, lo, up, c=tuple(c), frame=frame), (axis, side, j)
                lo[j], up[j] = (-w, 0.0) if side < 0 else (0.0, w)
                assert not _box(g, lo, up, c=tuple(c), frame=frame), (axis, side, j)


def test_the_free_bound_is_the_box_s_half_diagonal():
    """On a plane of slope 4 (f = 4 x - 0.04, in the object for x < 0.01; not
    a distance, so the bound trusts it too far), a box whose centre reads
    more than its half-diagonal is passed as free unseen, and one whose
    centre reads less is cut across its long side, whose lower half's centre
    is in the object. Boxes x in [0, 2h], y and z in [-0.003, 0.003]: the
    centre reads 4 h - 0.04 against sqrt(h^2 + 2 * 0.003^2)."""
    g = _surface(_plane(4.0, 0.0, 0.0, -0.04))
    # h = 0.014: 0.016 > sqrt(0.000214) = 0.01463.
    assert _box(g, (0.0, -0.003, -0.003), (0.028, 0.003, 0.003))
    # h = 0.0135: 0.014 < sqrt(0.00020025) = 0.01415; x in [0, 0.0135]
    # then reads 4 * 0.00675 - 0.04 = -0.013 at its centre.
    assert not _box(g, (0.0, -0.003, -0.003), (0.027, 0.003, 0.003))


def _exact_cube(p):
    q = np.abs(p) - HALF_BOX
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def test_free_box_against_a_dense_lattice_on_random_boxes():
    """Random oriented boxes against the cube's exact distance on a 0.25 mm
    lattice of each box: a box whose nearest lattice point is outside by more
    than a cell reads free; one with a point deeper than a cell reads not free
    (the bisection's leaves are a cell wide, their half-diagonal 0.87 cells;
    the trilinear grid adds under 0.15 cells at the cube's edges)."""
    g = _surface(_cube())
    rng = np.random.default_rng(53)
    decided = 0
    for _ in range(150):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        frame = tuple(tuple(float(v) for v in q[:, i]) for i in range(3))
        c = rng.uniform(-0.025, 0.025, 3)
        lo = -rng.uniform(0.001, 0.012, 3)
        hi = rng.uniform(0.001, 0.012, 3)
        u = [np.arange(lo[i], hi[i] + 1e-9, 0.00025) for i in range(3)]
        ua, ue, ub = np.meshgrid(*u, indexing="ij")
        pts = c + ua[..., None] * q[:, 0] + ue[..., None] * q[:, 1] + ub[..., None] * q[:, 2]
        nearest = _exact_cube(pts.reshape(-1, 3)).min()
        got = _box(g, lo, hi, c=tuple(c), frame=frame)
        if nearest > CELL:
            assert got, (c, lo, hi, nearest)
            decided += 1
        elif nearest < -CELL:
            assert not got, (c, lo, hi, nearest)
            decided += 1
    assert decided >= 100


#: half_open, min_width, pad_width, pad_height, finger_length, reach, pad_depth
GRIP = np.array([0.03, 0.005, 0.01, 0.01, 0.02, 0.1, 0.004])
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
    assert not _box(g, (0.0, 0.0, 0.0), (0.001, 0.0005, 0.0005), c=(-0.035, -0.045, -0.029))
    rng = np.random.default_rng(52)
    for p in rng.uniform(origin + 0.001, hi - 0.001, (20, 3)):
        ref = 0.3 * p[0] - 0.5 * p[1] + 0.8 * p[2] + 0.01
        assert jaws.field_at(g, *p) == pytest.approx(ref, abs=1e-8)
    # Lines that start exactly on the grid's lower y face and upper z face, in
    # an object there: on the face is still inside the grid.
    slab = _surface(np.where(_nodes()[1] < -0.03, -1.0, 1.0) * 0.01)
    assert not _box(slab, (-0.001, 0.0, -0.001), (0.001, 0.005, 0.001), c=(0.0, ORIGIN[1], 0.0))
    top = _surface(np.where(_nodes()[2] > 0.03, -1.0, 1.0) * 0.01)
    z_top = ORIGIN[2] + CELL * (N - 1)
    assert not _box(top, (-0.001, -0.001, -0.005), (0.001, 0.001, 0.0), c=(0.0, 0.0, z_top))


def test_the_fingers_and_the_palm_are_checked_as_boxes():
    """GRIP's hand: pad faces at +-0.03 about c, fingers 4 mm thick outside
    them and 10 mm across (along e = a x b = -y), from the tip (c + 5 mm
    along b) back to the palm face (c - 20 mm); the palm 68 mm wide, back
    0.1 m from there. The cube spans +-0.01."""
    g = _surface(_cube())
    # Only the finger's tip region meets the cube's bottom face: the finger
    # spans x in [-0.010, -0.006] and z in [-0.031, -0.006]; the palm
    # (z <= -0.031) and the other finger (x >= 0.054) are clear.
    assert _close(g, (0.024, 0.0, -0.011))[0] == 1
    # Only the palm meets the cube: at c = (0.038, 0, 0.035) it spans x in
    # [0.004, 0.072] and z in [-0.085, 0.015]; the near finger (x in [0.004,
    # 0.008], z from 0.015 up) is above the cube.
    assert _close(g, (0.038, 0.0, 0.035))[0] == 1
    # A finger's body through the cube, approaching along +z and along +y.
    assert _close(g, (0.024, 0.0, 0.012))[0] == 1
    assert _close(g, (0.024, 0.012, 0.0), b=(0.0, 1.0, 0.0))[0] == 1
    # The same along y (each component of the boxes' frame is used).
    assert _close(g, (0.0, 0.038, 0.035), a=(0.0, 1.0, 0.0))[0] == 1
    assert _close(g, (0.0, -0.038, 0.035), a=(0.0, 1.0, 0.0))[0] == 1


def test_a_finger_s_outer_side_and_the_palm_s_edge_collide():
    """Parts of the hand that lines on the pads' inner faces and the palm's
    centre line do not reach: the physics check's gripper has them."""
    # A wall 8 mm thick (|x| < 0.004), the jaws centred 36 mm off it: the
    # near pad's face is 2 mm clear of the wall, its finger's outer 3 mm
    # (x from 0.001) in it. Without the finger's depth the jaws would meet
    # nothing (code 2).
    wall = _surface(np.abs(_nodes()[0]) - 0.004)
    grip = GRIP.copy()
    grip[6] = 0.005
    assert _close(wall, (0.036, 0.0, 0.0), grip=grip)[0] == 1
    grip[6] = 0.001
    assert _close(wall, (0.036, 0.0, 0.0), grip=grip)[0] == 2
    # The palm's edge: 10 mm across (y in [0.007, 0.017] at c_y = 0.012), so
    # 3 mm of it is over the cube, while the jaws' axis (y = 0.012) misses it.
    g = _surface(_cube())
    assert _close(g, (0.0, 0.012, 0.025))[0] == 1
    assert _close(g, (0.0, 0.012, 0.0))[0] == 2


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
