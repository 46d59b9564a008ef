"""Every cache and the result store are keyed by the resolved configuration and
the results version (issue 26, items 1, 2 and 4): a horizon change, a changed
policy or scheme default and a results-version bump each invalidate, and a
cosmetic change (argument order, the progress bar) does not."""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import pytest

from mabgrasp.bandits.correlated import CorrelatedTopTwo
from mabgrasp.dataset.store import ResultStore, read_records
from mabgrasp.dataset.tasks import ObjectOutcome, PlanConfig, make_task
from mabgrasp.experiments.parallel import _cached, run_study
from mabgrasp.experiments.schemes import distributed_key
from mabgrasp.experiments.study import PolicySpec, StudyConfig, paper_policies

#: Calls of the fake run below (processes=1 runs it in this process).
CALLS: list = []


def _fake_run(job) -> dict:
    cfg, i = job
    CALLS.append(i)
    return {"run": i, "horizons": [p.horizon for p in cfg.policies]}


def _study(h: int) -> StudyConfig:
    # No Gittins: run_study would build its index tables first.
    return StudyConfig(runs=2, policies=paper_policies((), adaptive_horizon=h))


def _runs(cfg, tmp_path, progress=False) -> list:
    return run_study(cfg, processes=1, progress=progress, job=_fake_run,
                     run_dir=tmp_path / ".runs")


def test_adaptive_horizon_invalidates_the_runs_and_the_study_cache(tmp_path):
    """Issue item 1: ``paper_policies(adaptive_horizon=15_000)`` and ``5_000``."""
    a, b = _study(15_000), _study(5_000)
    assert a.key() != b.key()
    CALLS.clear()
    first = _runs(a, tmp_path)
    assert CALLS == [0, 1]
    assert _runs(a, tmp_path, progress=True) == first and CALLS == [0, 1], "a cosmetic change"
    second = _runs(b, tmp_path)
    assert CALLS == [0, 1, 0, 1], "the 5,000 horizon reused the 15,000 runs"
    assert {h for r in second for h in r["horizons"]} == {None, 5_000}
    ctx = {"out": tmp_path}
    assert _cached(a.key(), ctx, "study", lambda: "a") == "a"
    assert _cached(b.key(), ctx, "study", lambda: "b") == "b"
    assert _cached(b.key(), ctx, "study", lambda: "recomputed") == "b"


def test_policy_defaults_reach_the_key(monkeypatch):
    """Issue item 2: a default not in ``kwargs`` (ttts-corr's ``max_tries``, the
    correlated kernel, the split scheme's ``min_round_pulls``) changes the key."""
    cfg = StudyConfig(policies=(PolicySpec("ttts-corr", "ttts-corr"),))
    dist = distributed_key(cfg, 3, 20_000)
    plan = PlanConfig(policy="ttts-corr").hash()
    before = cfg.key()
    beta, tries = CorrelatedTopTwo.__init__.__defaults__
    monkeypatch.setattr(CorrelatedTopTwo.__init__, "__defaults__", (beta, tries + 1))
    assert cfg.key() != before
    assert PlanConfig(policy="ttts-corr").hash() != plan
    monkeypatch.undo()
    assert cfg.key() == before

    import mabgrasp.bandits.correlated as corr

    monkeypatch.setattr(corr, "DEFAULT_KERNEL",
                        replace(corr.DEFAULT_KERNEL, center_scale=1.5))
    assert cfg.key() != before
    assert PlanConfig(policy="ttts-corr").hash() != plan
    monkeypatch.undo()

    import mabgrasp.distributed.settings as settings

    @dataclasses.dataclass(frozen=True)
    class Changed(settings.DistributedConfig):
        min_round_pulls: int = 400

    monkeypatch.setattr(settings, "DistributedConfig", Changed)
    assert distributed_key(cfg, 3, 20_000) != dist


def test_results_version_bump_invalidates_every_cache(monkeypatch, tmp_path):
    """Issue item 4 (and the study caches): a bump of ``RESULTS_VERSION`` re-plans."""
    import mabgrasp.version as version

    cfg, study = PlanConfig(n_grasps=30, max_pulls=120, grid_size=24, seed=2), _study(5_000)
    task = make_task(0, "disc", cfg)
    out = ObjectOutcome(task=task, result={"best_arm": 0, "p_f": 0.5}, error_type="", error="",
                        wall_s=0.0, node="n", pid=1)
    with ResultStore(tmp_path / "r.jsonl") as st:
        assert st.append(out)
        assert st.is_done("disc", "", PlanConfig(**cfg.to_dict()).hash())
    CALLS.clear()
    _runs(study, tmp_path)
    key, h = study.key(), cfg.hash()
    monkeypatch.setattr(version, "RESULTS_VERSION", version.RESULTS_VERSION + 1)
    assert study.key() != key
    bumped = PlanConfig(**cfg.to_dict())
    assert bumped == cfg and bumped.hash() != h
    with ResultStore(tmp_path / "r.jsonl") as st:
        assert not st.is_done("disc", "", bumped.hash()), "an older version's answer kept"
    _runs(study, tmp_path)
    assert CALLS == [0, 1, 0, 1]
    ctx = {"out": tmp_path}
    monkeypatch.undo()
    assert _cached("k", ctx, "x", lambda: 1) == 1
    monkeypatch.setattr(version, "RESULTS_VERSION", version.RESULTS_VERSION + 1)
    assert _cached("k", ctx, "x", lambda: 2) == 2


def test_a_model_s_results_version_re_plans_its_objects_only(monkeypatch, tmp_path):
    """A stored answer is keyed by its model's results tag: moving the mesh
    model's version re-plans a mesh object and keeps a planar one."""
    import mabgrasp.mesh.inputs as mesh_inputs
    from mabgrasp.models import registry

    cfg = PlanConfig(n_grasps=30, max_pulls=120, grid_size=24, seed=2)
    mug = tmp_path / "mug.ply"
    mug.write_bytes(b"ply")
    tasks = [make_task(0, "disc", cfg), make_task(1, str(mug), cfg)]
    with ResultStore(tmp_path / "r.jsonl") as st:
        for t in tasks:
            assert st.append(ObjectOutcome(task=t, result={"best_arm": 0, "p_f": 0.5},
                                           error_type="", error="", wall_s=0.0, node="n",
                                           pid=1))
    (line,) = [r for r in read_records(tmp_path / "r.jsonl") if r["path"] == str(mug)]
    assert line["model_results"] == f"mesh-{mesh_inputs.RESULTS_VERSION}"
    monkeypatch.setattr(mesh_inputs, "RESULTS_VERSION", mesh_inputs.RESULTS_VERSION + 1)
    registry._suffix_tag.cache_clear()
    try:
        with ResultStore(tmp_path / "r.jsonl") as st:
            assert st.is_done("disc", "", cfg.hash())
            assert not st.is_done(str(mug), tasks[1].sha256, cfg.hash()), "stale mesh answer"
    finally:
        registry._suffix_tag.cache_clear()


def test_cosmetic_changes_keep_the_keys():
    """Keyword order and the summary/settings spelling of one plan config are one key."""
    from mabgrasp.config.resolve import resolve

    a = StudyConfig(policies=(PolicySpec("p", "pruning", (("period", 1500), ("fraction", 0.1))),))
    b = StudyConfig(policies=(PolicySpec("p", "pruning", (("fraction", 0.1), ("period", 1500))),))
    assert a.key() == b.key()
    # The explicit default is the default.
    c = StudyConfig(policies=(PolicySpec("p", "pruning", (("period", 1500),)),))
    assert c.key() == a.key()
    cfg = PlanConfig(n_grasps=30, max_pulls=120, grid_size=24, seed=2)
    assert PlanConfig.from_dict(cfg.to_dict()).hash() == cfg.hash()
    assert PlanConfig.from_resolved(cfg.resolved()).hash() == cfg.hash()
    assert PlanConfig.from_resolved(resolve("original")).hash() != cfg.hash()


@pytest.mark.parametrize("field,value", [("horizon", 5_000), ("check_every", 50),
                                         ("init_pulls", 1), ("order", "misleading")])
def test_every_field_a_run_reads_is_in_the_key(field, value):
    base = StudyConfig()
    assert replace(base, **{field: value}).key() != base.key()


def test_a_changed_policy_param_replans_and_a_progress_bar_does_not(tmp_path, toy_model_file):
    """A policy's own parameter (``policy_params``) is in the store's key; the
    progress bar is not. One object and no cluster: planned in this process."""
    from mabgrasp.dataset.run import RunCounts, plan_many

    path = str(toy_model_file("ring", 40, 7))
    store = tmp_path / "r.jsonl"

    def run(**kwargs):
        counts = RunCounts()
        outs = list(plan_many([path], store=store, counts=counts, policy="ttts",
                              max_pulls=300, **kwargs))
        return counts.skipped, len(outs)

    assert run(policy_params={"beta": 0.3}) == (0, 1)
    assert run(policy_params={"beta": 0.3}, progress=True) == (1, 0), "a cosmetic change"
    assert run(policy_params={"beta": 0.4}) == (0, 1), "another beta reused the stored plan"
    assert run(policy_params={"beta": 0.4}) == (1, 0)


def test_where_a_policys_cache_lives_is_no_part_of_the_key(tmp_path):
    """Gittins' ``cache_dir`` (declared ``key_exempt``) changes no decision: the
    same key; its ``gamma`` does."""
    base = PlanConfig(policy="gittins", n_grasps=30, max_pulls=120)
    moved = PlanConfig(policy="gittins", policy_params={"cache_dir": str(tmp_path)},
                       n_grasps=30, max_pulls=120)
    other = PlanConfig(policy="gittins", policy_params={"gamma": 0.99}, n_grasps=30,
                       max_pulls=120)
    assert moved.hash() == base.hash()
    assert other.hash() != base.hash()
    study = StudyConfig(policies=(PolicySpec("g", "gittins", (("cache_dir", str(tmp_path)),)),))
    assert study.key() == StudyConfig(policies=(PolicySpec("g", "gittins"),)).key()
