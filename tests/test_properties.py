"""Property-based tests (Hypothesis) of invariants that hold for every input:
force closure under a rigid motion of the contacts, the posterior's
independence of update order, and the image frame's round trip (issue 26)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.planar.quality.closure import antipodal, force_closure
from mabgrasp.planar.shapes import ImageFrame

coord = st.floats(-20.0, 20.0, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)
friction = st.floats(0.05, 1.5, allow_nan=False)


def _unit(t: float) -> np.ndarray:
    return np.array([math.cos(t), math.sin(t)])


def _margin(c1, n1, c2, n2, mu) -> float:
    """Distance, in angle, of the antipodal test from its boundary: each contact's
    angle between the segment and its inward (or outward) normal against
    ``atan(mu)``. Examples within 1e-6 rad of it are left out: rounding may
    flip a test there, and a rigid motion rounds differently."""
    d = (c2 - c1) / np.linalg.norm(c2 - c1)
    half = math.atan(mu)
    out = []
    for n, s in ((n1, 1.0), (n2, -1.0)):
        cos = float(np.clip(np.dot(-n, s * d), -1.0, 1.0))
        a = math.acos(cos)
        out += [abs(a - half), abs((math.pi - a) - half)]
    return min(out)


@settings(max_examples=300, deadline=None)
@given(coord, coord, angle, coord, coord, angle, friction, angle, coord, coord)
def test_force_closure_is_invariant_under_a_rigid_motion(x1, y1, t1, x2, y2, t2, mu, rot,
                                                          tx, ty):
    c1, c2 = np.array([x1, y1]), np.array([x2, y2])
    assume(np.linalg.norm(c2 - c1) > 1e-2)
    n1, n2 = _unit(t1), _unit(t2)
    assume(_margin(c1, n1, c2, n2, mu) > 1e-6)
    r = np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]])
    t = np.array([tx, ty])
    before = (bool(force_closure(c1, n1, c2, n2, mu)), bool(antipodal(c1, n1, c2, n2, mu)))
    after = (bool(force_closure(r @ c1 + t, r @ n1, r @ c2 + t, r @ n2, mu)),
             bool(antipodal(r @ c1 + t, r @ n1, r @ c2 + t, r @ n2, mu)))
    assert before == after
    # The two tests agree (the module's claim), and swapping the contacts changes nothing.
    assert before[0] == before[1]
    assert bool(force_closure(c2, n2, c1, n1, mu)) == before[0]


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 12).flatmap(lambda k: st.tuples(
    st.just(k), st.lists(st.tuples(st.integers(0, k - 1), st.booleans()), min_size=1,
                         max_size=60))), st.randoms(use_true_random=False))
def test_posterior_does_not_depend_on_update_order(case, rnd):
    k, obs = case
    arms = np.array([a for a, _ in obs], np.int64)
    rewards = np.array([r for _, r in obs], np.float64)
    batch = BetaPosterior(k)
    batch.update(arms, rewards)
    perm = list(range(len(obs)))
    rnd.shuffle(perm)
    shuffled, one_by_one = BetaPosterior(k), BetaPosterior(k)
    shuffled.update(arms[perm], rewards[perm])
    for i in perm:
        one_by_one.update(arms[i : i + 1], rewards[i : i + 1])
    for p in (shuffled, one_by_one):
        np.testing.assert_array_equal(p.alpha, batch.alpha)
        np.testing.assert_array_equal(p.beta, batch.beta)
    # Counts, exactly: the prior plus successes, the prior plus failures.
    np.testing.assert_array_equal(batch.alpha - 1, np.bincount(arms, rewards, k))
    np.testing.assert_array_equal(batch.beta - 1, np.bincount(arms, 1 - rewards, k))


@settings(max_examples=200, deadline=None)
@given(coord, coord, st.floats(0.0, 60.0), st.floats(0.05, 40.0), angle,
       st.lists(st.tuples(coord, coord), min_size=1, max_size=8))
def test_image_frame_round_trip(ox, oy, centre, scale, rot, points):
    r = ((math.cos(rot), -math.sin(rot)), (math.sin(rot), math.cos(rot)))
    frame = ImageFrame(origin=(ox, oy), centre=centre, scale=scale, width=100, height=100,
                       rotation=r)
    p = np.array(points)
    img = frame.to_image(p)
    np.testing.assert_allclose(frame.to_grid(img), p, rtol=0, atol=1e-9 * (1 + scale) * 100)
    # Lengths scale by `scale` (a similarity: rotation and uniform scaling).
    if len(p) > 1:
        np.testing.assert_allclose(np.linalg.norm(img[1:] - img[0], axis=1),
                                   scale * np.linalg.norm(p[1:] - p[0], axis=1),
                                   rtol=1e-9, atol=1e-9 * scale * 100)
