"""Digests of representative results: what :data:`mabgrasp.version.RESULTS_VERSION` pins.

Each digest is an MD5 of the arrays and fields that a seed determines (a
plan's trace and answer, a study run's curves), so a change of code that
changes any result changes a digest. ``tests/test_results_version.py``
compares them with ``tests/results_pins.json``; ``experiments/digest_runs.py
--pin`` rewrites that file (and must be accompanied by a bump of
``RESULTS_VERSION`` when a digest moved).

The serial digests (:func:`serial_digests`): every registered policy on
synthetic Bernoulli arms and on the live sampler of a built-in shape, the
replayed table of the ``original`` protocol's kind (every arm pulled once
first), the paper's misleading order (Fig. 6) and a Table I cell (the shared
table sweep under ``original``, one object). The distributed digests
(:func:`distributed_digests`) need Ray: both schemes on synthetic arms.
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["result_digest", "value_digest", "serial_digests", "distributed_digests",
           "policy_runs", "replay_runs"]

#: The built-in shape of the live-sampler digests.
SHAPE = "fish"


def result_digest(result) -> str:
    """MD5 of a :class:`~mabgrasp.planning.result.PlanResult`'s trace and answer
    (the fields ``experiments/digest_runs.py`` has always digested)."""
    h = hashlib.md5()
    for key in ("pulls", "best", "mean", "ci_low", "ci_high"):
        h.update(np.ascontiguousarray(result.trace[key]).tobytes())
    h.update(repr((result.best_arm, result.p_f, result.ci_low, result.ci_high, result.pulls,
                   result.stop_reason)).encode())
    return h.hexdigest()


def value_digest(value, skip: tuple = ("seconds", "wall_s", "decision_s", "sampling_s")) -> str:
    """MD5 of nested dicts, lists, arrays and numbers (keys in ``skip``, the
    timings, left out)."""
    h = hashlib.md5()

    def feed(v) -> None:
        if isinstance(v, dict):
            for k in sorted(v, key=str):
                if k not in skip:
                    h.update(repr(k).encode())
                    feed(v[k])
        elif isinstance(v, list | tuple):
            h.update(b"[")
            for x in v:
                feed(x)
            h.update(b"]")
        elif isinstance(v, np.ndarray):
            h.update(repr((v.dtype.str, v.shape)).encode())
            h.update(np.ascontiguousarray(v).tobytes())
        else:
            h.update(repr(v).encode())

    feed(value)
    return h.hexdigest()


def _problem(n_grasps: int, seed: int):
    from mabgrasp.models.registry import build_model

    return build_model(SHAPE, None, n_grasps=n_grasps, seed=seed)


def policy_runs(problem=None):
    """``(label, policy, result)`` of every registered policy on 300 synthetic arms
    (3,000 pulls) and on the live sampler of ``problem`` (default :data:`SHAPE`,
    K = 200; 2,000 pulls)."""
    from mabgrasp.bandits import BernoulliArms
    from mabgrasp.bandits.registry import POLICY_NAMES, make_policy
    from mabgrasp.planning.planner import Planner, build_stopping

    rng = np.random.default_rng(0)
    sources = (("synthetic", BernoulliArms(rng.beta(2, 5, size=300), seed=3), 3000),
               (SHAPE, (problem or _problem(200, 0)).sampler(0), 2000))
    for label, source, budget in sources:
        for name in POLICY_NAMES:
            planner = Planner(source, make_policy(name), build_stopping(budget), seed=7,
                              check_every=50)
            yield label, name, planner.run()


def replay_runs(problem=None, order: str = "natural"):
    """Thompson, top-two, Gittins and thompson-corr on a (K, 1000) outcome table
    replayed in order (every arm pulled once first, 2,000 pulls); ``order=
    "misleading"`` replays the paper's worst case (Fig. 6) instead."""
    from mabgrasp.bandits.registry import make_policy
    from mabgrasp.experiments.replay import SharedTableSource
    from mabgrasp.planning.planner import Planner, build_stopping

    problem = problem if problem is not None else _problem(200, 0)
    table = problem.sampler(5).outcome_table(1000)
    if order == "misleading":
        table = table.misleading(top=problem.n_arms // 2)
    for name in ("thompson", "ttts", "gittins", "thompson-corr"):
        planner = Planner(SharedTableSource(table.outcomes, problem), make_policy(name),
                          build_stopping(2000), seed=5, check_every=50, init_pulls=1)
        yield name, planner.run()


def table1_cell_run() -> dict:
    """The first Table I cell under ``original`` on one object, as the table
    computes it (:func:`~mabgrasp.experiments.shared_runs.run_sweep_shared`)."""
    from mabgrasp.experiments.setups import table1_cells
    from mabgrasp.experiments.shared_runs import run_sweep_shared
    from mabgrasp.experiments.study import PolicySpec, StudyConfig

    cfg = StudyConfig(runs=1, n_grasps=100, horizon=2000, check_every=100, protocol="original",
                      shared_table=True, table_samples=300, init_pulls=1, fresh_top=0,
                      policies=(PolicySpec("thompson", "thompson"),))
    return run_sweep_shared((cfg, 0, table1_cells("original")[:1]))


def serial_digests() -> dict:
    """Every serial digest by name (about 20 s on a quiet core, JIT compilation
    included). BLAS runs on one thread, as a dataset's objects are planned
    (:func:`~mabgrasp.dataset.tasks.plan_object`): the GPIS fit's last bits
    must not depend on the machine's core count."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):
        problem = _problem(200, 0)
        out = {f"{label} {name}": result_digest(r) for label, name, r in policy_runs(problem)}
        for order in ("natural", "misleading"):
            for name, r in replay_runs(problem, order):
                out[f"replay {order} {name}"] = result_digest(r)
        out["table1 original rotation low"] = value_digest(table1_cell_run())
    return out


def distributed_digests(arms) -> dict:
    """Both distributed schemes on ``arms`` (Ray must be up), 2 workers, 1,600 pulls."""
    from mabgrasp.distributed import plan_distributed

    out = {}
    for scheme, m in (("batch", 8), ("split", 2)):
        r = plan_distributed(arms, "thompson", scheme=scheme, workers=2, arms_per_round=m,
                             max_pulls=1600, seed=3)
        out[f"distributed {scheme}"] = result_digest(r)
    return out
