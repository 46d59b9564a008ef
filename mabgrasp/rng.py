"""Counter-based random streams.

Every Monte-Carlo draw in the reward sampler is a pure function of
``(seed, stream, i, j, n)``: a SplitMix64-style hash (Steele, Lea & Flood,
"Fast splittable pseudorandom number generators", OOPSLA 2014) of the counter
tuple, turned into uniforms and Box–Muller normals. Because nothing is carried
from one draw to the next, the sample for (arm k, its j-th pull) does not depend
on batch sizes, ordering or how many processes share the work.
"""

#: numba cache salt: c3290399111539ef (tools/numba_salt.py)
from __future__ import annotations

import math

import numba
import numpy as np

from mabgrasp.errors import ConfigError, check_int

#: Stream identifiers; part of the reproducibility contract, never renumber them.
STREAM_APPROACH = 1
STREAM_POSE = 2
STREAM_SHAPE = 3
STREAM_SHAPE_INDEPENDENT = 4
STREAM_POLICY = 5
STREAM_SYNTHETIC = 6
STREAM_FRICTION = 7

#: Tags of the numpy Generators derived from a user seed, ``generator(seed, TAG, ...)``;
#: part of the reproducibility contract, never renumber them.
TAG_PROBLEM = 0x6D616267  # observation noise and candidate grasps
TAG_PLANNER = 0x706C616E  # a planner's policy decisions
TAG_RECOMMEND = 0x72656331  # tie-breaks of best-arm recommendations
TAG_POLICY_OWN = 0x6F776E73  # a policy's own draws outside select() (pruning, halving)
TAG_SPLIT = 0x73706C74  # the split scheme's assignment of arms to subsets
TAG_COORD = 0x636F6F72  # the coordinator's batch decisions
TAG_SUBSET = 0x73756273  # a subset's decisions
TAG_LEADER = 0x6C656164  # a subset's leader tie-breaks
TAG_CANDIDATES = 0x63616E64  # the code's candidates, one set for every shape (grasps.py, shared)

#: Seeds are integers in [0, SEED_LIMIT): what the 64-bit stream key represents exactly.
SEED_LIMIT = 1 << 64

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0


@numba.njit(inline="always", cache=True)
def mix64(z: np.uint64) -> np.uint64:
    """SplitMix64 finaliser: a bijective avalanche on 64 bits."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@numba.njit(inline="always", cache=True)
def hash_counter(key: np.uint64, stream: int, i: int, j: int, n: int) -> np.uint64:
    """Hash of the counter ``(key, stream, i, j, n)``; each field mixed in turn."""
    h = mix64(np.uint64(key) ^ mix64(np.uint64(stream) * _GOLDEN + _GOLDEN))
    h = mix64(h ^ (np.uint64(i) + _GOLDEN))
    h = mix64(h ^ (np.uint64(j) * _M1 + _GOLDEN))
    h = mix64(h ^ (np.uint64(n) * _M2 + _GOLDEN))
    return h


@numba.njit(inline="always", cache=True)
def to_unit(h: np.uint64) -> float:
    """Map 64 random bits to a uniform in the open interval (0, 1)."""
    return float(h >> _S11) * _INV53 + 0.5 * _INV53


@numba.njit(inline="always", cache=True)
def normal_pair(key: np.uint64, stream: int, i: int, j: int, n: int):
    """Two independent standard normals for counter ``(.., n)`` by Box–Muller."""
    u1 = to_unit(hash_counter(key, stream, i, j, 2 * n))
    u2 = to_unit(hash_counter(key, stream, i, j, 2 * n + 1))
    r = math.sqrt(-2.0 * math.log(u1))
    t = 6.283185307179586 * u2
    return r * math.cos(t), r * math.sin(t)


@numba.njit(cache=True)
def normals_block(key: np.uint64, stream: int, ids: np.ndarray, j: int, size: int) -> np.ndarray:
    """Standard normals ``out[b, m]`` for counter ``(key, stream, ids[b], j, m)``.

    Parameters
    ----------
    ids : (B,) int64
        First counter field of each row (for example a shape-sample index).
    size : int
        Normals per row.

    Returns
    -------
    (B, size) float64
    """
    out = np.empty((ids.shape[0], size))
    half = (size + 1) // 2
    for b in range(ids.shape[0]):
        for m in range(half):
            z0, z1 = normal_pair(key, stream, ids[b], j, m)
            out[b, 2 * m] = z0
            if 2 * m + 1 < size:
                out[b, 2 * m + 1] = z1
    return out


def check_seed(seed: object, name: str = "seed") -> int:
    """``seed`` as an ``int`` in ``[0, 2**64)``, or :class:`~mabgrasp.errors.ConfigError`.

    Larger or negative seeds would alias others (the stream key keeps 64 bits).
    """
    s = check_int(name, seed, 0)
    if s >= SEED_LIMIT:
        raise ConfigError(f"{name} must be < 2**64, got {seed!r}")
    return s


def generator(seed: int, tag: int, *counters: int) -> np.random.Generator:
    """The numpy Generator of ``(seed, tag, *counters)``: one stream per use, so
    that drawing from one never shifts another (``tag``: a ``TAG_*`` above)."""
    return np.random.default_rng([int(seed), int(tag), *(int(c) for c in counters)])


class DeferredGenerator:
    """:func:`generator` of ``(seed, tag, *counters)``, made on first use.

    Building a seeded Generator costs microseconds (its seed sequence); the
    planner hands one to every recommendation for tie-breaks, which most
    recommendations never draw. The draws, when made, are the same
    Generator's: attribute access forwards to it.
    """

    __slots__ = ("_args", "_rng")

    def __init__(self, seed: int, tag: int, *counters: int) -> None:
        self._args = (seed, tag, *counters)
        self._rng = None

    def __getattr__(self, name: str):
        # Called only for names not found on this object: the Generator's own.
        if self._rng is None:
            self._rng = generator(*self._args)
        return getattr(self._rng, name)


def seed_key(seed: int) -> np.uint64:
    """Turn a user seed (any Python int) into the 64-bit key of all streams."""
    s = int(seed) & 0xFFFFFFFFFFFFFFFF
    return np.uint64(int(mix64(np.uint64((s + int(_GOLDEN)) & 0xFFFFFFFFFFFFFFFF))))


def generator_key(rng: np.random.Generator) -> np.uint64:
    """A fresh 64-bit stream key from an explicit numpy Generator (one raw word of
    its bit generator: ten times cheaper than ``rng.integers``)."""
    return np.uint64(rng.bit_generator.random_raw())
