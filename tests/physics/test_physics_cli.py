"""``mabgrasp simulate`` and ``plan --simulate``: bad input is one line and exit 2."""

from __future__ import annotations

import json
import os
import shutil
import sys

import pytest

from mabgrasp.cli.main import main


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("mabgrasp: error:")
    return err


def test_a_file_that_is_not_a_plan_is_refused(tmp_path, capsys):
    f = tmp_path / "x.json"
    f.write_text(json.dumps({"hello": 1}))
    assert main(["simulate", str(f)]) == 2
    assert "not a plan" in _err(capsys)
    f.write_text("no json here\n")
    assert main(["simulate", str(f)]) == 2
    assert "not a plan" in _err(capsys)


def test_a_plan_of_a_changed_file_is_refused(tmp_path, capsys, kimia_dir):
    img = tmp_path / "shape.png"
    shutil.copy(sorted(kimia_dir.glob("*.png"))[0], img)
    plan = {"shape": str(img), "sha256": "0" * 64, "best_arm": 0, "seed": 0}
    f = tmp_path / "plan.json"
    f.write_text(json.dumps(plan))
    assert main(["simulate", str(f)]) == 2
    assert "has changed since it was planned" in _err(capsys)


def test_missing_engine_names_the_extra(monkeypatch, capsys):
    monkeypatch.delitem(sys.modules, "mujoco", raising=False)
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now raises ImportError
    assert main(["plan", "box", "--grasps", "5", "--max-pulls", "5", "--simulate", "2"]) == 2
    assert 'pip install "mabgrasp[sim]"' in _err(capsys)


def test_plan_then_simulate_round_trip(tmp_path, capsys):
    pytest.importorskip("mujoco")
    args = ["plan", "box", "--grasps", "20", "--max-pulls", "200", "--grid", "24", "--json"]
    assert main([*args, "--simulate", "3"]) == 0
    d = json.loads(capsys.readouterr().out)
    sim = d["simulated"]
    assert sim["trials"] == 3 and sim["arm"] == d["best_arm"]
    f = tmp_path / "plan.json"
    f.write_text(json.dumps(d))
    assert main(["simulate", str(f), "--trials", "3", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)["simulated"]
    # Same plan, same seed: the same trials as the plan's own --simulate.
    assert {k: again[k] for k in ("successes", "reasons", "seed")} == {
        k: sim[k] for k in ("successes", "reasons", "seed")
    }


def test_result_store_records_are_plans(tmp_path):
    from mabgrasp.physics.plans import read_plans

    ok = {
        "format": 1,
        "path": "box",
        "sha256": "",
        "status": "ok",
        "config": {"settings": {"problem": {"n_grasps": 5}}},
        "result": {"best_arm": 3, "seed": 0},
    }
    bad = {
        "format": 1,
        "path": "/x/y.png",
        "sha256": "",
        "status": "error",
        "result": None,
        "error": "unreadable image",
    }
    f = tmp_path / "results.jsonl"
    f.write_text(json.dumps(ok) + "\n" + json.dumps(bad) + "\n")
    plans = read_plans(str(f))
    assert plans[0] == {
        "shape": "box",
        "sha256": "",
        "result": ok["result"],
        "settings": {"problem": {"n_grasps": 5}},
    }
    assert plans[1] == {"shape": "/x/y.png", "error": "unreadable image"}


def test_plan_json_with_provenance_and_simulation_reads_back():
    # The jobs client reads plan --json through PlanResult.from_dict: the keys the
    # physics check adds must not break it.
    from mabgrasp.planning.result import PlanResult

    d = {
        "best_arm": 1,
        "p_f": 0.5,
        "ci_low": 0.4,
        "ci_high": 0.6,
        "pulls": 10,
        "wall_s": 0.1,
        "decision_s": 0.0,
        "sampling_s": 0.1,
        "policy": "thompson",
        "seed": 0,
        "stop_reason": "budget",
        "sha256": "ab",
        "settings": {"problem": {}},
        "simulated": {"trials": 3},
    }
    r = PlanResult.from_dict(d)
    assert r.extra["sha256"] == "ab" and r.extra["simulated"] == {"trials": 3}


@pytest.mark.ray
def test_a_store_checked_as_ray_tasks_gives_the_serial_answers(tmp_path):
    pytest.importorskip("mujoco")
    import ray

    from mabgrasp.physics.plans import read_plans, simulate_plan

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    settings = {"problem": {"n_grasps": 10, "grid_size": 24}, "stopping": {"max_pulls": 50}}
    lines = []
    for shape in ("box", "disc"):
        from mabgrasp.config.build import plan_configured
        from mabgrasp.config.resolve import resolve
        from mabgrasp.planning.output import plan_json

        cfg = resolve("stated", overrides=settings)
        problem, result, posterior = plan_configured(cfg, shape)
        lines.append(
            {
                "format": 1,
                "path": shape,
                "sha256": "",
                "status": "ok",
                "config": {"settings": settings},
                "result": plan_json(problem, result),
            }
        )
    lines.append(
        {
            "format": 1,
            "path": "gone.png",
            "sha256": "",
            "status": "error",
            "result": None,
            "error": "unreadable image",
        }
    )
    f = tmp_path / "results.jsonl"
    f.write_text("".join(json.dumps(x) + "\n" for x in lines))
    plans = read_plans(str(f))
    serial = [simulate_plan(p, 2) for p in plans[:2]]
    if not ray.is_initialized():
        ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    from mabgrasp.distributed.simulate import simulate_many

    got = list(simulate_many(plans, 2))
    assert [g["shape"] for g in got] == ["box", "disc", "gone.png"]
    assert got[2] == {"shape": "gone.png", "error": "unreadable image"}
    for a, b in zip(serial, got[:2], strict=True):
        a["simulated"].pop("wall_s")
        b["simulated"].pop("wall_s")
        assert a["simulated"] == b["simulated"]
