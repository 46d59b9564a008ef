"""The split scheme's arm-subset actors and the messages they exchange.

:class:`SubsetActor` runs one policy on one disjoint subset of the arms (the
Glazebrook–Wilkinson split) and samples its own pulls on the CPU of the worker
actor that hosts it (:meth:`~mabgrasp.distributed.workers.SampleWorker.restore_subset`),
through the serial planner's stepper (:class:`~mabgrasp.planning.stepper.Stepper`:
the fused numba loop when the policy has one), with the
subset's arms mapped to the sampler's (:class:`SubsetSource`). It works in
numbered rounds. Everything a round draws comes from a generator seeded by
``(seed, subset, round)``, and the actor refuses a round unless it holds the
state that round starts from, so a restarted actor is re-sent its checkpoint
(posterior slice from the coordinator, policy state from the driver) and re-runs
the round with identical arms, pull indices and rewards.
"""

from __future__ import annotations

import copy
import pickle
import time
import zlib
from dataclasses import dataclass

import numpy as np
import ray

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.bandits.step import warm_up
from mabgrasp.distributed.ray_helpers import compact_indices, node_id
from mabgrasp.errors import MabgraspError, check_int
from mabgrasp.planning.stepper import Stepper
from mabgrasp.rng import TAG_LEADER, TAG_SUBSET, generator

__all__ = ["StaleStateError", "SubsetActor", "SubsetConfig", "SubsetRound", "SubsetSource"]


class StaleStateError(MabgraspError):
    """An arm-subset actor was asked for a round its state does not start from
    (it was restarted); the driver re-sends the checkpoint and asks again."""


@dataclass(frozen=True)
class _Narrowed:
    """An integer array stored in the narrowest signed type that holds it."""

    dtype: str
    data: np.ndarray


#: Integer arrays smaller than this are packed as they are.
_NARROW_MIN = 1024


def _narrow(v):
    if isinstance(v, dict):
        return {k: _narrow(x) for k, x in v.items()}
    if isinstance(v, np.ndarray) and v.dtype.kind == "i" and v.size >= _NARROW_MIN:
        lo, hi = int(v.min()), int(v.max())
        for t in (np.int8, np.int16, np.int32):
            info = np.iinfo(t)
            if info.bits < 8 * v.dtype.itemsize and info.min <= lo and hi <= info.max:
                return _Narrowed(v.dtype.str, v.astype(t))
    return v


def _widen(v):
    if isinstance(v, dict):
        return {k: _widen(x) for k, x in v.items()}
    if isinstance(v, _Narrowed):
        return v.data.astype(np.dtype(v.dtype))
    return v


def pack_state(state: dict) -> bytes:
    """A policy's ``state_dict()`` as compressed bytes, the subsets' checkpoint on
    the wire: Thompson's index state is ~240 KB at 500 arms, mostly constant,
    which Ray would move through the object store every round; compressed it
    is ~6 KB and travels inline. Integer arrays are first stored in the
    narrowest type that holds their values (Thompson's are small indices in
    int64): lossless, and zlib then has a quarter of the bytes to compress.
    Only this package's own actors produce it (no user input is unpickled)."""
    return zlib.compress(pickle.dumps(_narrow(state), protocol=5), 1)


def unpack_state(blob: bytes) -> dict:
    """The inverse of :func:`pack_state` (every array back in its own dtype)."""
    return _widen(pickle.loads(zlib.decompress(blob)))


def _cat(parts: list, dtype) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0, dtype=dtype)


class SubsetSource:
    """One subset's view of a reward source: its arm ``i`` is the source's arm
    ``arm_ids[i]``, so every reward is the source's reward of (global arm, pull).

    Parameters
    ----------
    source : reward source
        The whole problem's (``pull``, and ``rewards_ahead`` or ``live_rewards``).
    arm_ids : (n_s,) int64
        The subset's global arm ids.
    """

    def __init__(self, source, arm_ids: np.ndarray) -> None:
        self.source = source
        self.arm_ids = np.ascontiguousarray(arm_ids, dtype=np.int64)
        self.n_arms = int(self.arm_ids.size)
        if hasattr(source, "rewards_ahead"):
            # Only then: the planner's fused loop takes the cached path exactly
            # when the source has this method.
            self.rewards_ahead = self._rewards_ahead

    def pull(self, arms: np.ndarray, pulls: np.ndarray) -> np.ndarray:
        """Rewards of local ``arms`` at pull indices ``pulls``."""
        return self.source.pull(self.arm_ids[np.asarray(arms, dtype=np.int64)], pulls)

    def _rewards_ahead(self, arms, pulls, width: int):
        return self.source.rewards_ahead(self.arm_ids[np.asarray(arms, dtype=np.int64)],
                                         pulls, width)

    def live_rewards(self):
        """The source's live rewards (:class:`~mabgrasp.models.contract.LiveRewards`,
        indexed by global arm), or None."""
        live = getattr(self.source, "live_rewards", None)
        return None if live is None else live()


class SubsetActor:
    """Runs one policy on one subset of the arms, round by round, and samples
    that subset's pulls itself (Glazebrook and Wilkinson's independent
    sub-problems): no sample pool between a subset's decision and its rewards.

    Samples are pure functions of (seed, arm, pull), so where a pull is
    evaluated changes no answer. The actor syncs with the coordinator once a
    round, through the driver. It is created empty and configured by
    :meth:`restore`, which carries everything a round needs, so a restarted
    actor (or one reused by a later plan) is brought up to date by the same call.
    """

    def __init__(self) -> None:
        self.config: SubsetConfig | None = None
        self.version: int | None = None
        self.posterior: BetaPosterior | None = None
        self.counts: np.ndarray | None = None
        self.policy: Policy | None = None
        self.source = None
        self._source_version: int | None = None
        self._stepper: Stepper | None = None
        self.samples = 0

    def restore(self, version: int, config: SubsetConfig, policy: Policy,
                state: tuple[np.ndarray, np.ndarray], policy_state: bytes | None) -> int:
        """Load a configuration and a checkpoint: the state after rounds ``< version``.

        Parameters
        ----------
        version : int
            The next round this state starts.
        config : SubsetConfig
        policy : Policy
            A prepared policy; the actor works on a shallow copy.
        state : ((n_s,) alpha, (n_s,) beta)
            This subset's posterior slice (from the coordinator).
        policy_state : bytes or None
            ``pack_state(policy.state_dict())`` after round ``version - 1``
            (:attr:`SubsetRound.policy_state`); None for a fresh start.
        """
        cfg = config
        if self.source is None or self._source_version != cfg.source_version:
            # A private copy: object-store arrays are read-only, and numba
            # compiles separate specialisations for read-only arrays.
            self.source = copy.deepcopy(ray.get(cfg.source[0]))
            self._source_version = cfg.source_version
            self.samples = 0
        self.config = cfg
        alpha, beta = state
        self.posterior = BetaPosterior.from_arrays(alpha, beta, cfg.alpha0, cfg.beta0)
        # Pull indices continue where the counted samples end, so a re-run of a
        # round asks for exactly the (arm, pull) pairs of the lost attempt.
        self.counts = np.rint(self.posterior.pulls).astype(np.int64)
        if self.policy is None:
            # Load the numba kernels here, not inside the first round.
            warm_up(policy)
        pol = copy.copy(policy)
        pol.prepare(cfg.context)
        if policy_state:
            pol.load_state_dict(unpack_state(policy_state))
        self.policy = pol
        view = SubsetSource(self.source, cfg.arms)
        # One stepper from round to round: its fused loop's reward cache is
        # part of what a seed produces (where stretches stop).
        self._stepper = Stepper(pol, self.posterior, self.counts, None,
                                width=min(cfg.sub_batch, int(cfg.arms.size)), source=view,
                                fused=True)
        self.version = int(version)
        return self.version

    def _check_round(self, round_index: int) -> None:
        if self.config is None or self.version != round_index:
            raise StaleStateError(
                f"arm-subset actor holds the state before round {self.version}, "
                f"asked for round {round_index}")

    def run_round(self, round_index: int, n_pulls: int) -> SubsetRound:
        """Pull ``n_pulls`` times on this subset, as its policy decides.

        Parameters
        ----------
        round_index : int
        n_pulls : int

        Raises
        ------
        StaleStateError
            The actor does not hold the state this round starts from.
        """
        self._check_round(round_index)
        cfg = self.config
        sid, seed, arms_s = cfg.subset_id, cfg.seed, cfg.arms
        post, policy, st = self.posterior, self.policy, self._stepper
        st.rng = generator(seed, TAG_SUBSET, sid, int(round_index))
        decide0, sample0, steps0 = st.decide_s, st.sample_s, st.decisions
        arms_out, rewards_out = [], []
        done = 0
        while done < n_pulls:
            local, rewards = st.advance(int(n_pulls) - done)
            arms_out.append(arms_s[local])
            rewards_out.append(rewards.copy())
            done += int(local.size)
        decide, sample = st.decide_s - decide0, st.sample_s - sample0
        steps = st.decisions - steps0
        self.samples += done
        lrng = generator(seed, TAG_LEADER, sid, int(round_index))
        leader = int(policy.recommend(post, lrng))
        self.version = int(round_index) + 1
        return SubsetRound(
            subset=sid, round=int(round_index), arms=compact_indices(_cat(arms_out, np.int64)),
            rewards=_cat(rewards_out, np.uint8), leader=int(arms_s[leader]),
            policy_state=pack_state(policy.state_dict()), decide_s=decide, sample_s=sample,
            steps=steps, leader_pulls=int(self.counts[leader]))

    def evaluate(self, round_index: int, arms: np.ndarray, pulls: np.ndarray) -> SubsetRound:
        """Rewards of given (global arm, pull index) pairs, of any subset: the
        split scheme's final contest (:func:`~mabgrasp.distributed.split.contest_shares`).

        Nothing is learnt: the subset's posterior and policy are untouched (the
        contest is the plan's last round; the coordinator applies its rewards).

        Raises
        ------
        StaleStateError
            The actor does not hold the state this round starts from.
        """
        self._check_round(round_index)
        arms = np.asarray(arms, dtype=np.int64)
        pulls = np.asarray(pulls, dtype=np.int64)
        t0 = time.perf_counter()
        rewards = self.source.pull(arms, pulls)
        sample = time.perf_counter() - t0
        self.samples += int(arms.size)
        self.version = int(round_index) + 1
        return SubsetRound(
            subset=self.config.subset_id, round=int(round_index), arms=compact_indices(arms),
            rewards=rewards,
            leader=-1, policy_state=b"", decide_s=0.0, sample_s=sample, steps=0,
            leader_pulls=0)

    def stats(self) -> dict:
        """Samples evaluated since the source was loaded."""
        return {"samples": self.samples}

    def node_id(self) -> str:
        return node_id()

    def ping(self) -> int:
        return -1 if self.config is None else self.config.subset_id


@dataclass(frozen=True)
class SubsetConfig:
    """What an arm-subset actor is told about its plan (sent with each restore).

    Attributes
    ----------
    subset_id : int
    arms : (n_s,) int64
        The subset's global arm ids, sorted.
    seed : int
    context : PolicyContext
        The subset's problem as its policy sees it (its arms' grasp features).
    source : list of one ObjectRef
        The reward source in the object store (in a list, so Ray passes the
        reference and the actor fetches it only when ``source_version`` is new).
    source_version : int
        Which plan's source that is.
    sub_batch : int
        Arms per decision.
    alpha0, beta0 : float
        Beta prior.
    """

    subset_id: int
    arms: np.ndarray
    seed: int
    context: PolicyContext
    source: list
    source_version: int
    sub_batch: int
    alpha0: float = 1.0
    beta0: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "sub_batch", check_int("sub_batch", self.sub_batch, 1))
        object.__setattr__(self, "arms", np.asarray(self.arms, dtype=np.int64))


@dataclass(frozen=True)
class SubsetRound:
    """What an arm-subset actor sends back after a round.

    Attributes
    ----------
    subset, round : int
    arms : (n,) uint16, int32 or int64
        Global arm ids pulled, in order, in the narrowest of those types
        (:func:`~mabgrasp.distributed.workers.compact_indices`): a 10,000-pull
        round is then 20 KB of ids and travels inline, not through the object
        store, and goes on to the coordinator as it came.
    rewards : (n,) uint8
    leader : int
        The subset's best-arm estimate (global id; -1 from :meth:`SubsetActor.evaluate`).
    policy_state : bytes
        ``pack_state(policy.state_dict())`` after the round (empty from
        :meth:`SubsetActor.evaluate`, which changes no state): the checkpoint the
        driver keeps and sends back with a restore.
    decide_s, sample_s : float
        Seconds deciding and sampling.
    steps : int
        Decisions made.
    leader_pulls : int
        The leader's pulls so far (where its contest pulls start).
    """

    subset: int
    round: int
    arms: np.ndarray
    rewards: np.ndarray
    leader: int
    policy_state: bytes
    decide_s: float
    sample_s: float
    steps: int
    leader_pulls: int
