"""Pieces of the distributed planner that need no Ray cluster."""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.distributed.coordinator import Coordinator
from mabgrasp.distributed.settings import DistributedConfig, resolve_source
from mabgrasp.errors import ConfigError
from mabgrasp.planning.planner import build_stopping


def test_coordinator_applies_each_batch_once_and_stops_globally():
    coord = Coordinator(4, build_stopping(1000, 0.2, "interval"), seed=1)
    arms = np.array([2, 2, 2, 2, 2, 2, 2, 2, 1, 0])
    rewards = np.array([1, 1, 1, 1, 1, 1, 1, 1, 0, 0], dtype=np.uint8)
    v = coord.sync(0, [((0, 0), arms, rewards)])
    assert v.applied == 10 and v.best == 2 and v.pulls == 10
    assert v.stop is None
    # A retried sync with the same key changes nothing.
    v = coord.sync(0, [((0, 0), arms, rewards)])
    assert v.applied == 0 and v.duplicates == 1 and v.pulls == 10
    assert float(coord.posterior.pulls.sum()) == 10
    # Eq. 5 fires once the best arm's interval is narrow enough.
    many = np.full(40, 2)
    v = coord.sync(1, [((1, 0), many, np.ones(40, dtype=np.uint8))])
    assert v.stop == "interval" and coord.stop_round == 1
    # With leaders, the best is chosen among them only.
    v = coord.sync(2, [], leaders=np.array([0, 1]), check=False)
    assert v.best in (0, 1)
    res = coord.result()
    assert res["counted"] == 50 and res["updates"] == 2
    assert list(res["trace"]["pulls"]) == [10, 10, 50, 50]


def test_coordinator_count_records_what_its_posterior_user_applied():
    # The batch scheme updates the coordinator's posterior itself; count then
    # judges exactly as sync would have after applying the same batches.
    arms = np.array([2, 2, 1, 0, 2])
    rewards = np.array([1, 1, 0, 0, 1], dtype=np.uint8)
    applied = Coordinator(3, build_stopping(100), seed=4)
    counted = Coordinator(3, build_stopping(100), seed=4)
    a = applied.sync(0, [((0,), arms, rewards)])
    counted.posterior.update(arms, rewards)
    c = counted.count(0, [((0,), arms.size)])
    assert a == c
    assert applied.result()["posterior_sha256"] == counted.result()["posterior_sha256"]
    assert counted.result()["updates"] == 1 and counted.result()["counted"] == 5


def test_both_schemes_are_strategies_behind_one_interface():
    import inspect

    from mabgrasp.distributed import facade
    from mabgrasp.distributed.batch import BatchScheme
    from mabgrasp.distributed.scheme import Scheme
    from mabgrasp.distributed.split import SplitScheme

    members = {n for n, _ in inspect.getmembers(Scheme, inspect.isfunction)
               if not n.startswith("_")}
    for cls in (BatchScheme, SplitScheme):
        assert members <= set(dir(cls)), cls
        assert not set(cls.__mro__) - {cls, object}, "a scheme is not a mixin"
    from mabgrasp.distributed.settings import SCHEMES

    assert tuple(facade.SCHEMES) == SCHEMES  # every valid name has its strategy
    source = inspect.getsource(facade)
    for branch in ('scheme == "', "scheme != \"", 'scheme in ("', "isinstance(self.scheme"):
        assert branch not in source


def test_posterior_digest_tells_apart_the_same_counts_on_other_arms():
    stop = build_stopping(1000)
    a, b, c = (Coordinator(3, stop) for _ in range(3))
    a.sync(0, [((0,), np.array([0, 1]), np.array([1, 0], dtype=np.uint8))])
    b.sync(0, [((5,), np.array([1, 0]), np.array([0, 1], dtype=np.uint8))])
    c.sync(0, [((0,), np.array([0, 1]), np.array([0, 1], dtype=np.uint8))])
    assert a.posterior_digest() == b.posterior_digest()
    assert a.posterior_digest() != c.posterior_digest()
    assert a.result()["counted"] == c.result()["counted"] == 2


@pytest.mark.parametrize("kw", [
    {"workers": 0}, {"workers": 1.5}, {"arms_per_round": 0}, {"scheme": "tree"},
    {"rounds_in_flight": 0}, {"sub_batch": 0}, {"contest_fraction": 0.9},
    {"recovery_timeout_s": float("nan")}, {"rule": "nope", "epsilon": 0.1},
    {"workers": True},
])
def test_config_rejects_bad_values(kw):
    with pytest.raises(ConfigError) as info:
        DistributedConfig(**kw)
    assert "\n" not in str(info.value)


def test_config_checks_arms_per_round_against_k():
    DistributedConfig(arms_per_round=10).check_arms(10)
    with pytest.raises(ConfigError, match=r"\[1, 10\]"):
        DistributedConfig(scheme="split", arms_per_round=11).check_arms(10)


def test_resolve_source_accepts_problems_and_reward_sources(clear_arms):
    assert resolve_source(clear_arms) is clear_arms
    with pytest.raises(ConfigError, match="reward source"):
        resolve_source(object())


def test_compact_indices_round_trip_at_every_width():
    from mabgrasp.distributed.ray_helpers import compact_indices

    for arr, dtype in ((np.array([0, 7, 65_535]), np.uint16),
                       (np.array([-1, 5]), np.int32),
                       (np.array([70_000, 3]), np.int32),
                       (np.array([1 << 40, 2]), np.int64),
                       (np.zeros(0, dtype=np.int64), np.uint16)):
        out = compact_indices(arr)
        assert out.dtype == dtype
        np.testing.assert_array_equal(out.astype(np.int64), arr)


def test_packed_policy_state_round_trips_and_travels_inline():
    # The subsets' checkpoint on the wire: Thompson's index state at 500 arms
    # mid-run is ~240 KB as arrays; packed it must fit under Ray's 100 KiB
    # inline limit and load back to the same state (same next decisions).
    from mabgrasp.bandits import make_policy
    from mabgrasp.bandits.context import PolicyContext
    from mabgrasp.bandits.posterior import BetaPosterior
    from mabgrasp.distributed.subset import pack_state, unpack_state
    from mabgrasp.rng import generator

    pol = make_policy("thompson")
    pol.prepare(PolicyContext(500, 5000, seed=0))
    post = BetaPosterior(500)
    rng = generator(0, 1)
    for i in range(1500):
        a = pol.select(post, rng, 1)
        r = np.array([i % 3 == 0], np.uint8)
        post.update(a, r)
        pol.observe(a, r, post)
    state = pol.state_dict()
    blob = pack_state(state)
    assert sum(v.nbytes for v in state.values()) > 200_000 and len(blob) < 100 * 1024
    back = unpack_state(blob)
    assert set(back) == set(state)
    for k, v in state.items():
        np.testing.assert_array_equal(back[k], v)
    twin = make_policy("thompson")
    twin.prepare(PolicyContext(500, 5000, seed=0))
    twin.load_state_dict(back)
    draws = [pol.select(post, generator(5, i), 1)[0] for i in range(20)]
    assert draws == [twin.select(post, generator(5, i), 1)[0] for i in range(20)]


def test_contest_shares_cover_every_leader_pull_once_and_split_grids():
    from mabgrasp.distributed.split import contest_shares

    n = 250
    for m, block in ((2, 32), (3, 32), (2, 1), (5, 64)):
        # One leader per subset, pulled about equally often so far (as leaders are).
        leaders = np.arange(m) * 97 + 7
        starts = np.array([121, 88, 140, 97, 130][:m])
        shares = contest_shares(leaders, starts, n, m, block)
        assert len(shares) == m
        got = sorted((int(a), int(p)) for arms, pulls in shares for a, p in zip(arms, pulls,
                                                                               strict=True))
        want = sorted((int(a), int(s) + i) for a, s in zip(leaders, starts, strict=True)
                      for i in range(n))
        assert got == want  # exactly each leader's next n pulls, each once
        owned = [set((pulls // block).tolist()) for _, pulls in shares]
        for i in range(m):
            for j in range(i + 1, m):
                assert not owned[i] & owned[j]  # a grid block is sampled by one subset
        # Under CRN, each subset samples fewer grid blocks than pulling its own
        # leader would (at least n / block blocks).
        own = min(len(set(((s + np.arange(n)) // block).tolist())) for s in starts)
        assert max(len(o) for o in owned) < own


def test_packed_state_keeps_each_arrays_dtype():
    from mabgrasp.distributed.subset import pack_state, unpack_state

    state = {"small": np.arange(5000, dtype=np.int64) % 100,
             "mid": np.arange(5000, dtype=np.int64) * 10,
             "wide": np.arange(5000, dtype=np.int64) << 40,
             "floats": np.linspace(0, 1, 5000), "nested": {"x": np.full(2000, -1, np.int64)},
             "scalar": 3}
    back = unpack_state(pack_state(state))
    for k in ("small", "mid", "wide", "floats"):
        assert back[k].dtype == state[k].dtype
        np.testing.assert_array_equal(back[k], state[k])
    assert back["nested"]["x"].dtype == np.int64 and (back["nested"]["x"] == -1).all()
    assert back["scalar"] == 3
