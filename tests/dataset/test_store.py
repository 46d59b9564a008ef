"""The result store: durable appends, torn-line repair, resume without duplicates."""

from __future__ import annotations

import json

import pytest

from mabgrasp.dataset.store import ResultStore, StoreError, read_records, record_result, summarize
from mabgrasp.dataset.tasks import ObjectOutcome, PlanConfig, make_task, plan_object
from mabgrasp.errors import ConfigError

CFG = PlanConfig(n_grasps=30, max_pulls=120, grid_size=24, seed=2)


def _outcome(path: str, cfg: PlanConfig = CFG, p_f: float = 0.5) -> ObjectOutcome:
    task = make_task(0, path, cfg)
    result = {"best_arm": 3, "p_f": p_f, "ci_low": p_f - 0.1, "ci_high": p_f + 0.1,
              "pulls": 120, "wall_s": 0.01, "decision_s": 0.0, "sampling_s": 0.0,
              "policy": cfg.policy, "seed": cfg.seed, "stop_reason": "budget", "extra": {},
              "j1": [1.0, 2.0], "j2": [3.0, 4.0], "contacts": None}
    return ObjectOutcome(task=task, result=result, error_type="", error="", wall_s=0.02,
                         node="n1", pid=1)


def test_append_reopen_skips_and_never_duplicates(tmp_path):
    out = tmp_path / "r.jsonl"
    a, b = _outcome("disc"), _outcome("box", p_f=0.7)
    with ResultStore(out) as st:
        assert st.append(a) and st.append(b)
        assert not st.append(a), "a second line for a done object"
    with ResultStore(out) as st:
        assert len(st) == 2
        assert st.is_done("disc", "", CFG.hash())
        assert not st.is_done("disc", "", PlanConfig(n_grasps=31).hash()), "other config"
        assert not st.append(b)
        assert st.append(_outcome("disc", PlanConfig(n_grasps=31)))
    recs = list(read_records(out))
    assert [(r["path"], r["config"]["n_grasps"]) for r in recs] == \
        [("disc", 30), ("box", 30), ("disc", 31)]
    assert recs[0]["config"] == CFG.to_dict() and recs[0]["config_hash"] == CFG.hash()
    assert record_result(recs[1]).p_f == 0.7


def test_changed_file_is_planned_again(tmp_path):
    f = tmp_path / "a.png"
    f.write_bytes(b"one")
    with ResultStore(tmp_path / "r.jsonl") as st:
        st.append(_outcome(str(f)))
        f.write_bytes(b"two")
        fresh = make_task(0, str(f), CFG)
        assert not st.is_done(fresh.path, fresh.sha256, CFG.hash())


def test_torn_last_line_is_cut_off_on_open(tmp_path):
    out = tmp_path / "r.jsonl"
    with ResultStore(out) as st:
        st.append(_outcome("disc"))
        st.append(_outcome("box"))
    whole = out.read_bytes()
    line2 = whole.splitlines(keepends=True)[1]
    out.write_bytes(whole[: len(whole) - len(line2) // 2])  # a crash in the second write
    with ResultStore(out) as st:
        assert st.repaired_bytes == len(line2) - len(line2) // 2
        assert len(st) == 1 and not st.is_done("box", "", CFG.hash())
        assert st.append(_outcome("box"))
    lines = out.read_bytes().splitlines()
    assert [json.loads(ln)["path"] for ln in lines] == ["disc", "box"]


def test_second_writer_is_refused(tmp_path):
    out = tmp_path / "r.jsonl"
    with ResultStore(out), pytest.raises(StoreError, match="in use"):
        ResultStore(out)
    with ResultStore(out):  # released on close
        pass


def test_error_outcome_and_summary(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    failed = plan_object(make_task(0, str(bad), CFG))
    assert not failed.ok and failed.error_type == "ShapeError"
    assert "\n" not in failed.error and "cannot read an image" in failed.error
    out = tmp_path / "r.jsonl"
    with ResultStore(out) as st:
        st.append(failed)
        st.append(_outcome("disc", p_f=0.25))
        st.append(_outcome("box", p_f=0.75))
    s = summarize(out)
    assert (s.planned, s.failed, s.configs) == (2, 1, 1)
    assert s.p_f[0] == 0.25 and s.p_f[-1] == 0.75 and s.p_f_mean == 0.5
    assert s.failures == ((str(bad), "ShapeError", failed.error),)
    assert dict(s.histogram)[0.2] == 1 and dict(s.histogram)[0.7] == 1
    r = record_result(next(read_records(out)))
    assert r.best_arm == -1 and r.stop_reason == "failed"
    assert r.extra["error_type"] == "ShapeError"


def test_plan_config_is_validated():
    with pytest.raises(ConfigError, match="policy"):
        PlanConfig(policy="greedy")
    with pytest.raises(ConfigError, match="n_grasps"):
        PlanConfig(n_grasps=0)
    with pytest.raises(ConfigError, match="epsilon"):
        PlanConfig(epsilon=1.5)
    assert PlanConfig(n_grasps=10.0).n_grasps == 10
    assert PlanConfig.from_dict(CFG.to_dict()) == CFG
    assert CFG.hash() != PlanConfig(n_grasps=30, max_pulls=120, grid_size=24, seed=3).hash()
