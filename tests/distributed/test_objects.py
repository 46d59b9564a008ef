"""Object-parallel planning on Ray: plan_many, the CLI over a folder, resume after
``kill -9`` of the driver, and the experiments' study pool on the same engine."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mabgrasp.dataset.store import read_records
from mabgrasp.dataset.tasks import PlanConfig, make_task, plan_object

pytestmark = pytest.mark.ray

CFG = PlanConfig(n_grasps=60, max_pulls=400, grid_size=24, seed=5)
#: The fields that make an answer (not its timings).
ANSWER = ("best_arm", "p_f", "ci_low", "ci_high", "pulls", "stop_reason", "j1", "j2",
          "contacts")


def answer(d: dict) -> tuple:
    return tuple(json.dumps(d[k]) for k in ANSWER)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory, kimia_dir) -> Path:
    """Five Kimia shapes, an empty file and a file of text."""
    d = tmp_path_factory.mktemp("mixed")
    for name in sorted(os.listdir(kimia_dir))[:5]:
        shutil.copy(kimia_dir / name, d / name)
    (d / "empty.png").write_bytes(b"")
    (d / "text.png").write_text("not a png\n")
    return d


def test_mixed_folder_cli_one_error_line_each_exit_1(ray_session, mixed, tmp_path, capsys):
    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.cli.main import build_parser, main

    out = tmp_path / "r.jsonl"
    argv = ["plan", str(mixed), "--grasps", "60", "--max-pulls", "400", "--grid", "24",
            "--seed", "5", "--out", str(out), "--no-progress"]
    assert main(argv) == 1
    text = capsys.readouterr().out
    cli_cfg = PlanConfig.from_resolved(resolve_args(build_parser().parse_args(argv)))
    recs = list(read_records(out))
    assert len(recs) == 7 and len({r["path"] for r in recs}) == 7
    errors = {Path(r["path"]).name: r for r in recs if r["status"] == "error"}
    assert set(errors) == {"empty.png", "text.png"}
    assert all(r["error_type"] == "ShapeError" and r["error"] for r in errors.values())
    assert "5 planned, 2 failed: empty.png: ShapeError:" in text
    for r in recs:
        if r["status"] == "ok":
            # The CLI stores the whole resolved configuration; its summary fields
            # are the options given.
            assert r["config"] == cli_cfg.to_dict() and r["config_hash"] == cli_cfg.hash()
            assert {k: v for k, v in r["config"].items() if k != "settings"} == \
                {k: v for k, v in CFG.to_dict().items() if k != "settings"}
            assert r["sha256"] and r["node"] == ray_session.get_runtime_context().get_node_id()
            # The same object planned serially in this process: the same answer.
            ref = plan_object(make_task(0, r["path"], CFG)).result
            assert answer(r["result"]) == answer(ref)
    # A rerun plans nothing and writes nothing, and exits 1 while the two stored
    # failures remain (--retry-failed would plan them again).
    size = out.stat().st_size
    assert main(argv) == 1
    text = capsys.readouterr().out
    assert "0 planned, 0 failed, 7 already in" in text
    assert "2 objects failed in an earlier run" in text
    assert out.stat().st_size == size


def test_plan_many_same_answers_for_one_and_two_workers(ray_session, mixed):
    import mabgrasp

    runs = []
    for workers in (1, 2):
        outs = list(mabgrasp.plan_many(mixed, CFG, workers=workers))
        assert len(outs) == 7
        runs.append({o.task.path: (answer(o.result) if o.ok else o.error) for o in outs})
    assert runs[0] == runs[1]


def test_kill_9_of_the_driver_then_resume_gives_one_line_per_object(kimia_dir, tmp_path,
                                                                   ray_session, capsys):
    """The CLI in a subprocess (its own local Ray) is killed with SIGKILL once some
    lines are written; the rerun (the same command line, through main() on the
    session's Ray instance) completes the file with exactly one line each."""
    from mabgrasp.cli.main import main

    files = sorted(os.listdir(kimia_dir))[:14]
    d = tmp_path / "shapes"
    d.mkdir()
    for name in files:
        shutil.copy(kimia_dir / name, d / name)
    out = tmp_path / "r.jsonl"
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    argv = ["plan", str(d), "--grasps", "60", "--max-pulls", "2000", "--grid", "24",
            "--seed", "5", "--out", str(out), "--no-progress", "--workers", "2"]
    cmd = [sys.executable, "-m", "mabgrasp.cli.main", *argv]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.05)
        assert proc.poll() is None, f"finished before the kill: {proc.stderr.read()!r}"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.stderr.close()
    before = [r["path"] for r in read_records(out)]
    assert 3 <= len(before) < len(files)
    capsys.readouterr()
    rc = main(argv)
    stdout, stderr = capsys.readouterr()
    assert rc == 0, stderr
    after = [r["path"] for r in read_records(out)]
    assert sorted(after) == sorted(str(d / f) for f in files), "one line per object"
    assert after[: len(before)] == before
    assert f"{len(files) - len(before)} planned, 0 failed, {len(before)} already in" \
        in stdout
    assert out.read_bytes().endswith(b"\n")


def test_study_units_identical_for_one_and_two_workers(ray_session):
    from mabgrasp.experiments.parallel import StudyPool
    from mabgrasp.experiments.runs import _run_one
    from mabgrasp.experiments.study import PolicySpec, StudyConfig

    cfg = StudyConfig(runs=3, n_grasps=30, horizon=300, truth_samples=40, refine_arms=0,
                      play_samples=50, check_every=50, seed=4,
                      policies=(PolicySpec("thompson", "thompson"),
                                PolicySpec("uniform", "uniform")))
    jobs = [(cfg, i) for i in range(cfg.runs)]
    results = []
    for workers in (1, 2):
        with StudyPool(workers) as pool:
            results.append(list(pool.map(_run_one, jobs)))
    one, two = results
    assert [r["index"] for r in two] == [0, 1, 2]
    for a, b in zip(one, two, strict=True):
        assert a["spec"] == b["spec"] and a["truth_best"] == b["truth_best"]
        for label in ("thompson", "uniform"):
            for key in ("norm_pf", "ci_width", "best"):
                np.testing.assert_array_equal(a["policies"][label][key],
                                              b["policies"][label][key])
