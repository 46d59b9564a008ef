"""Grasps a planner without uncertainty would pick: the comparison of issue 24.

Both look at the nominal object only (the GPIS mean shape, the unperturbed
pose and grasp axis, the mean friction coefficient):

* :func:`ferrari_canny`: the epsilon quality of Ferrari & Canny ("Planning
  optimal grasps", ICRA 1992): the radius of the largest ball about the origin
  inside the convex hull of the contact wrenches (L1 grasp, unit contact
  forces on the friction-cone edges, torques divided by the object's radius
  ``rho`` so that forces and torques compare); 0 when not in force closure;
* :func:`nominal_choice`: a grasp in force closure on the nominal object,
  drawn uniformly among them (a binary test has no better tie-break; the best
  of them by epsilon is the Ferrari-Canny baseline).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from mabgrasp.rng import generator

#: Tag of the physics experiment's own draws (``mabgrasp.rng.generator``).
TAG_PHYSICS = 0x70687973


def nominal_mu(uncertainty) -> float:
    """The friction coefficient of the nominal object: the friction law's mean
    (the truncated normal's location, or the uniform law's midpoint)."""
    if uncertainty.friction == "uniform":
        return 0.5 * (uncertainty.mu_low + uncertainty.mu_high)
    return float(uncertainty.mu_mean)


def _edge_wrenches(c, n, mu: float, com, rho: float) -> np.ndarray:
    """The two unit friction-cone edge wrenches ``(f_x, f_y, tau / rho)`` of a contact."""
    u = -np.asarray(n, dtype=np.float64)
    t = np.array([-u[1], u[0]])
    out = []
    for sign in (1.0, -1.0):
        f = (u + sign * mu * t) / math.sqrt(1.0 + mu * mu)
        r = np.asarray(c, dtype=np.float64) - com
        out.append([f[0], f[1], (r[0] * f[1] - r[1] * f[0]) / rho])
    return np.array(out)


def epsilon_quality(c1, n1, c2, n2, mu: float, com, rho: float) -> float:
    """Ferrari-Canny epsilon of two planar frictional contacts.

    Parameters
    ----------
    c1, c2 : (2,) float
        Contacts (cells).
    n1, n2 : (2,) float
        Outward unit normals.
    mu : float
        Friction coefficient.
    com : (2,) float
        Torque origin (cells).
    rho : float
        Torque scale (cells), the object's radius about ``com``.

    Returns
    -------
    float
        Distance from the origin to the nearest face of the wrench tetrahedron,
        0 when the origin is not strictly inside it.
    """
    if not mu > 0:
        return 0.0
    w = np.vstack([_edge_wrenches(c1, n1, mu, com, rho), _edge_wrenches(c2, n2, mu, com, rho)])
    eps = math.inf
    for face in itertools.combinations(range(4), 3):
        other = ({0, 1, 2, 3} - set(face)).pop()
        a, b, c = w[list(face)]
        nrm = np.cross(b - a, c - a)
        size = float(np.linalg.norm(nrm))
        if size < 1e-12:
            return 0.0
        nrm /= size
        d0 = float(nrm @ (np.zeros(3) - a))
        d4 = float(nrm @ (w[other] - a))
        if d0 * d4 <= 0.0:
            return 0.0  # the origin is on the other side of this face
        eps = min(eps, abs(d0))
    return eps


def ferrari_canny(problem) -> np.ndarray:
    """Epsilon of every candidate on the nominal object (the GPIS mean shape).

    Grasps whose contacts are farther apart than the jaw width, or that miss,
    get 0.

    Returns
    -------
    (K,) float64
    """
    from mabgrasp.planar.quality.closure import force_closure
    from mabgrasp.planar.quality.contacts import MARCH_STEP, contacts_batch

    mean = np.ascontiguousarray(problem.gpis.mean, dtype=np.float64)
    com = np.asarray(problem.com, dtype=np.float64)
    ys, xs = np.nonzero(mean < 0)
    rho = float(np.max(np.hypot(xs - com[0], ys - com[1]))) if xs.size else 1.0
    mu = nominal_mu(problem.uncertainty)
    cand = problem.candidates
    k = len(cand)
    ok, c1, n1, c2, n2 = contacts_batch(
        mean[None],
        np.zeros(k, dtype=np.int64),
        np.ascontiguousarray(cand.centers, dtype=np.float64),
        np.ascontiguousarray(cand.angles, dtype=np.float64),
        float(cand.start_radius),
        float(MARCH_STEP),
    )
    ok &= np.linalg.norm(c2 - c1, axis=1) <= problem.jaw_width
    # The planner's own test first: epsilon is computed only where it says force
    # closure (about 15% of the candidates on Kimia-99 shapes).
    ok &= force_closure(c1, n1, c2, n2, np.full(k, mu))
    out = np.zeros(k)
    for i in np.flatnonzero(ok):
        out[i] = epsilon_quality(c1[i], n1[i], c2[i], n2[i], mu, com, max(rho, 1e-9))
    return out


def nominal_choice(epsilon: np.ndarray, seed: int) -> int:
    """A candidate drawn uniformly among those in force closure on the nominal
    object (``epsilon > 0``); the best by epsilon when none is.

    Parameters
    ----------
    epsilon : (K,) float
        :func:`ferrari_canny`.
    seed : int
    """
    ok = np.flatnonzero(epsilon > 0)
    if ok.size == 0:
        return int(np.argmax(epsilon))
    return int(generator(seed, TAG_PHYSICS, 1).choice(ok))
