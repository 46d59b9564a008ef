"""Policy state through ``state_dict()/load_state_dict()`` and the one decision step."""

import copy

import numpy as np
import pytest

from mabgrasp.bandits import BernoulliArms, BetaPosterior, PolicyContext
from mabgrasp.bandits.registry import POLICY_NAMES, build_policy, make_policy
from mabgrasp.bandits.step import apply, batch_size, step
from mabgrasp.errors import ConfigError
from mabgrasp.planning.planner import Planner, build_stopping

K, BUDGET, HALF = 60, 2400, 1100


@pytest.fixture(scope="module")
def gittins_table():
    from mabgrasp.bandits.gittins import build_table

    return build_table(0.98, 200)


def _fresh(name, table):
    return make_policy(name, table=table) if name == "gittins" else make_policy(name)


def _drive(policy, post, counts, rng, source, n):
    """``n`` pulls through the shared decision step; returns the arms pulled."""
    out = []
    done = 0
    while done < n:
        k = batch_size(policy, post, n - done)
        arms, j = step(policy, post, counts, rng, k)
        apply(policy, post, arms, source.pull(arms, j))
        out.append(arms)
        done += arms.size
    return np.concatenate(out)


def _plain(value) -> bool:
    """Arrays, numbers, strings, None and dicts/lists of them: no objects."""
    if isinstance(value, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in value.items())
    if isinstance(value, list | tuple):
        return all(_plain(v) for v in value)
    return value is None or isinstance(value, np.ndarray | int | float | bool | str | np.generic)


@pytest.mark.parametrize("name", POLICY_NAMES)
def test_state_dict_round_trips_every_policy_mid_run(name, gittins_table):
    source = BernoulliArms(np.linspace(0.2, 0.8, K), seed=5)
    ctx = PolicyContext(K, BUDGET, seed=9)
    pol = _fresh(name, gittins_table)
    pol.prepare(ctx)
    post, counts, rng = BetaPosterior(K), np.zeros(K, np.int64), np.random.default_rng(4)
    _drive(pol, post, counts, rng, source, HALF)
    state = pol.state_dict()
    assert _plain(state), state.keys()
    saved = (copy.deepcopy(state), post.alpha.copy(), post.beta.copy(), counts.copy(),
             copy.deepcopy(rng.bit_generator.state))
    ahead = _drive(pol, post, counts, rng, source, BUDGET - HALF)

    restored = _fresh(name, gittins_table)
    restored.prepare(ctx)
    restored.load_state_dict(saved[0])
    post2 = BetaPosterior.from_arrays(saved[1], saved[2])
    rng2 = np.random.default_rng()
    rng2.bit_generator.state = saved[4]
    again = _drive(restored, post2, saved[3].copy(), rng2, source, BUDGET - HALF)
    np.testing.assert_array_equal(again, ahead)
    np.testing.assert_array_equal(post2.alpha, post.alpha)
    assert restored.recommend(post2, np.random.default_rng(0)) == \
        pol.recommend(post, np.random.default_rng(0))


def test_load_state_dict_rejects_a_foreign_state():
    pol = make_policy("pruning")
    pol.reset(10, 100)
    with pytest.raises(ConfigError, match="missing"):
        pol.load_state_dict({"alive": np.ones(10, bool)})
    with pytest.raises(ConfigError, match="unexpected"):
        pol.load_state_dict({**pol.state_dict(), "extra": 1})


def test_state_leaves_out_caches_and_shared_tables(gittins_table):
    th = make_policy("thompson")
    th.reset(20, 100)
    assert set(th.state_dict()) == {"_fs", "_ist", "_gs"}  # not the 1.5 MB ladder
    g = make_policy("gittins", table=gittins_table)
    g.reset(20, 100)
    assert g.state_dict() == {}  # the index is a function of the posterior


def test_pruning_tie_breaks_come_from_its_own_stream():
    # The decision stream given to select() must not be what observe() prunes
    # with: two runs whose decision streams differ only after the last
    # decision prune the same arms.
    source = BernoulliArms(np.full(30, 0.5), seed=1)
    alive = []
    for tail_seed in (0, 1):
        pol = make_policy("pruning", period=50)
        pol.prepare(PolicyContext(30, 1000, seed=3))
        post, counts = BetaPosterior(30), np.zeros(30, np.int64)
        rng = np.random.default_rng(8)
        arms, j = step(pol, post, counts, rng, 50)
        rng.bit_generator.state = np.random.default_rng(tail_seed).bit_generator.state
        apply(pol, post, arms, source.pull(arms, j))
        alive.append(pol.alive.copy())
    assert (~alive[0]).sum() == 3
    np.testing.assert_array_equal(alive[0], alive[1])


def test_batch_size_rule():
    post = BetaPosterior(10)
    th, uni, lucb = make_policy("thompson"), make_policy("uniform"), make_policy("kl-lucb")
    for p in (th, uni, lucb):
        p.reset(10, 100)
    assert batch_size(th, post, 50) == 1  # sequential: one pull, then look
    assert batch_size(th, post, 50, width=8) == 8  # batch Thompson: M draws
    assert batch_size(uni, post, 50) == 50  # a fixed schedule: up to the room
    assert batch_size(uni, post, 50, width=8) == 8
    assert batch_size(lucb, post, 50, width=8) == 8  # every arm once first
    assert batch_size(th, post, 0, width=8) == 1


def test_policy_params_bind_to_the_policys_own_signature():
    g = build_policy("gittins", {"gamma": 0.9})
    assert g.gamma == 0.9
    # Another policy's parameter is refused, naming this policy's own.
    with pytest.raises(ConfigError, match=r"unknown parameter beta: policy 'gittins' takes gamma"):
        build_policy("gittins", {"gamma": 0.9, "beta": 0.3})
    with pytest.raises(ConfigError, match=r"policy 'ttts': beta must be"):
        build_policy("ttts", {"beta": 1.5})
    # A parameter the constructor passes on to its parent (**kwargs) is its own too.
    t = build_policy("ttts-corr", {"beta": 0.3, "cap": 10.0})
    assert (t.leader_prob, t.cap) == (0.3, 10.0)
    built = build_policy("uniform")
    assert build_policy(built) is built
    with pytest.raises(ConfigError, match="need a policy name"):
        build_policy(built, {"x": 1})


def test_cli_lists_the_registry():
    from mabgrasp.cli.main import build_parser

    plan = build_parser()._subparsers._group_actions[0].choices["plan"]
    (policy,) = [a for a in plan._actions if a.dest == "policy"]
    assert tuple(policy.choices) == POLICY_NAMES


def test_init_pulls_sweeps_every_arm_first_and_counts_it():
    source = BernoulliArms(np.linspace(0.1, 0.9, 25), seed=2)
    planner = Planner(source, "thompson", build_stopping(200), seed=1, init_pulls=1,
                      check_every=10)
    res = planner.run()
    assert res.pulls == 200
    assert planner.trace.pulls[:4] == [0, 10, 20, 30]
    assert np.all(planner.counts >= 1)
    # The sweep is arm order: after 10 pulls exactly arms 0..9 had one each.
    early = Planner(source, "thompson", build_stopping(200), seed=1, init_pulls=1,
                    check_every=10)
    early.run(max_steps=10)
    np.testing.assert_array_equal(early.counts, (np.arange(25) < 10).astype(np.int64))
    with pytest.raises(ConfigError):
        Planner(source, "thompson", build_stopping(200), init_pulls=-1)


def test_thompson_refuses_an_unprepared_or_resized_run():
    """No silent fresh index: an unprepared policy, or a posterior of another
    size, is an error (it used to reset the index and carry on)."""
    rng = np.random.default_rng(0)
    for name in ("thompson", "ttts"):
        pol = make_policy(name)
        with pytest.raises(ConfigError, match=rf"{name}: prepare\(\) the policy"):
            pol.select(BetaPosterior(10), rng, 1)
        pol.reset(10)
        assert pol.select(BetaPosterior(10), rng, 1).shape == (1,)
        with pytest.raises(ConfigError, match="prepared for 10 arms.*posterior of 12"):
            pol.select(BetaPosterior(12), rng, 1)
        with pytest.raises(ConfigError, match="prepared for 10 arms"):
            pol.fused_state(BetaPosterior(12))


@pytest.mark.parametrize("name", ["thompson-corr", "ttts-corr", "dexnet"])
def test_correlated_policy_is_bound_to_one_posterior(name):
    """The smoothed state belongs to one posterior: another one is an error until
    ``bind`` moves the run to it (it used to be rebuilt silently)."""
    rng = np.random.default_rng(1)
    pol = make_policy(name)
    pol.reset(K)
    a = BetaPosterior(K)
    arms = rng.integers(0, K, 200)
    rewards = (rng.random(200) < 0.4).astype(float)
    a.update(arms, rewards)
    pol.observe(arms, rewards, a)  # the first posterior of the run: bound
    pol.select(a, rng, 1)
    b = BetaPosterior.from_arrays(a.alpha.copy(), a.beta.copy(), 1.0, 1.0)
    b.update(np.array([3, 3, 3]), np.array([1.0, 1.0, 1.0]))
    for call in (lambda: pol.select(b, rng, 1), lambda: pol.recommend(b, rng),
                 lambda: pol.observe(np.array([0]), np.array([1.0]), b),
                 lambda: pol.fused_state(b)):
        with pytest.raises(ConfigError, match="bound to another posterior"):
            call()
    pol.bind(b)
    fresh = make_policy(name)
    fresh.reset(K)
    # Bound anew, its smoothed state is b's own, as a fresh run's on b.
    for got, want in zip(pol.smoothed(b), fresh.smoothed(b), strict=True):
        np.testing.assert_array_equal(got, want)
    pol.select(b, rng, 1)
    # prepare() starts an unbound run again.
    pol.reset(K)
    pol.select(a, rng, 1)


def test_a_policy_says_its_own_slow_preparation(tmp_path, capsys):
    """The CLI's warning before a long Gittins table build is the policy's own
    notice (no front end names gamma): said for an uncached slow table, not for
    a given table nor for policies without one."""
    from mabgrasp.cli.main import _policy_notice
    from mabgrasp.config.resolve import resolve

    slow = build_policy("gittins", {"gamma": 0.9999, "cache_dir": str(tmp_path)})
    assert "gamma 0.9999" in slow.notice()
    assert build_policy("thompson").notice() is None
    given = make_policy("gittins", gamma=0.9999, table=object())
    assert given.notice() is None
    cfg = resolve(overrides={"policy": {"name": "gittins",
                                        "params": {"gamma": 0.9999, "cache_dir": str(tmp_path)}}})
    _policy_notice(cfg)
    err = capsys.readouterr().err
    assert err.startswith("mabgrasp: building the Gittins table for gamma 0.9999"), err
