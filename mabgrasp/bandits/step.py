"""One decision step, shared by every planning loop.

The serial planner, the batch scheme's rounds and the split scheme's subsets
all decide with :func:`step` and learn with :func:`apply`, so there is one
batch-size rule (:func:`batch_size`) and one order of updates.
"""

#: numba cache salt: 3d3f3db2af964e95 (tools/numba_salt.py)
from __future__ import annotations

import numba
import numpy as np

from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior


def batch_size(
    policy: Policy, posterior: BetaPosterior, room: int, width: int | None = None
) -> int:
    """Pulls of the next decision.

    A policy's ``max_batch`` is how many pulls it may take before it must see
    their rewards. Serial loops (``width=None``) take that many, up to
    ``room``. A parallel scheme asks for ``width`` pulls at once: sequential
    policies (``max_batch == 1``) then make ``width`` independent draws (batch
    Thompson, Gittins top-M), and scheduled ones are still cut at the end of
    their schedule.

    Parameters
    ----------
    policy : Policy
    posterior : BetaPosterior
    room : int
        Pulls left before the caller must stop (a check point, the budget).
    width : int, optional
        Arms per decision of a parallel scheme.

    Returns
    -------
    int
        ``>= 1``.
    """
    mb = policy.max_batch(posterior)
    if width is None:
        k = mb
    else:
        k = width if mb == 1 else min(width, mb)
    return max(1, min(int(room), int(k)))


def step(
    policy: Policy, posterior: BetaPosterior, counts: np.ndarray, rng: np.random.Generator, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """Choose ``k`` pulls and number them.

    Parameters
    ----------
    policy : Policy
    posterior : BetaPosterior
    counts : (K,) int64
        Pulls so far per arm (advanced in place).
    rng : numpy.random.Generator
        The decision stream.
    k : int
        From :func:`batch_size`.

    Returns
    -------
    arms, pulls : (k,) int64
        The arms and the pull index ``j`` of each (its ``j``-th pull).
    """
    arms = np.asarray(policy.select(posterior, rng, k), dtype=np.int64)
    return arms, assign_pull_indices(counts, arms)


def apply(policy: Policy, posterior: BetaPosterior, arms: np.ndarray, rewards: np.ndarray) -> None:
    """Learn the rewards of a step: the posterior first, then the policy's hook."""
    posterior.update(arms, rewards)
    policy.observe(arms, rewards, posterior)


def assign_pull_indices(counts: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """Pull index ``j`` of each entry and advance ``counts`` in place.

    The ``i``-th occurrence of arm ``k`` in ``arms`` gets ``counts[k] + i``, so an
    arm pulled several times in one batch gets consecutive indices.

    Parameters
    ----------
    counts : (K,) int64
        Pulls so far per arm (updated).
    arms : (n,) int64

    Returns
    -------
    (n,) int64
    """
    arms = np.ascontiguousarray(arms, dtype=np.int64).ravel()
    if arms.size == 1:
        k = int(arms[0])
        j = counts[k]
        counts[k] += 1
        return np.array([j], dtype=np.int64)
    return _assign(counts, arms)


@numba.njit(cache=True)
def _assign(counts, arms):
    out = np.empty(arms.shape[0], dtype=np.int64)
    for i in range(arms.shape[0]):
        k = arms[i]
        out[i] = counts[k]
        counts[k] += 1
    return out


def warm_up(policy: Policy, n_arms: int = 1) -> None:
    """Make one draw on a throw-away copy of ``policy`` (``n_arms`` arms).

    The first draw in a process loads the policy's numba kernels (seconds in a
    fresh process); a scheme does it at set-up so that it is not charged to a plan.
    """
    import copy

    spare = copy.copy(policy)
    spare.reset(n_arms, 10)
    spare.select(BetaPosterior(n_arms), np.random.default_rng(0), 1)
