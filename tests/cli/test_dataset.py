"""``mabgrasp plan DIR`` as a new user meets it: subfolders, reruns, stored
failures, and no Ray when there is nothing (or one object) to plan."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from mabgrasp.dataset.store import read_records

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--grasps", "40", "--max-pulls", "200", "--grid", "24", "--seed", "3", "--no-progress"]


@pytest.fixture()
def nested(tmp_path, kimia_dir) -> Path:
    """Two Kimia images: one at the top, one in a subfolder (and one hidden)."""
    names = sorted(p.name for p in kimia_dir.iterdir())
    d = tmp_path / "shapes"
    (d / "sub").mkdir(parents=True)
    (d / ".hidden").mkdir()
    shutil.copy(kimia_dir / names[0], d / names[0])
    shutil.copy(kimia_dir / names[1], d / "sub" / names[1])
    shutil.copy(kimia_dir / names[2], d / ".hidden" / names[2])
    return d


def test_expand_paths_recurses_into_subfolders(nested):
    from mabgrasp.dataset.tasks import expand_paths

    got = [Path(p).relative_to(nested.resolve()) for p in expand_paths([nested])]
    assert len(got) == 2 and got[0].parent == Path(".") and got[1].parent == Path("sub")


def _cli(*argv: str) -> subprocess.CompletedProcess:
    """``main(argv)`` in a fresh interpreter; its last stdout line tells whether Ray
    was imported."""
    code = ("import sys, json\n"
            "from mabgrasp.cli.main import main\n"
            f"rc = main({list(argv)!r})\n"
            "print(json.dumps({'ray': 'ray' in sys.modules}))\n"
            "sys.exit(rc)\n")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def _ray_imported(r: subprocess.CompletedProcess) -> bool:
    return json.loads(r.stdout.strip().splitlines()[-1])["ray"]


def test_one_object_dataset_is_planned_without_ray(tmp_path, kimia_dir):
    d = tmp_path / "one"
    d.mkdir()
    name = sorted(p.name for p in kimia_dir.iterdir())[0]
    shutil.copy(kimia_dir / name, d / name)
    out = tmp_path / "r.jsonl"
    r = _cli("plan", str(d), "--out", str(out), *SMALL)
    assert r.returncode == 0, r.stderr
    assert "1 planned, 0 failed" in r.stdout
    assert not _ray_imported(r), "a one-object dataset started Ray"
    (rec,) = read_records(out)
    assert rec["status"] == "ok" and rec["path"] == str((d / name).resolve())


def _fill_store(paths, out: Path) -> None:
    """Plan ``paths`` into ``out`` one object at a time (each in-process)."""
    import mabgrasp
    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.cli.main import build_parser
    from mabgrasp.dataset.tasks import PlanConfig

    cfg = PlanConfig.from_resolved(resolve_args(build_parser().parse_args(
        ["plan", "x", *SMALL])))
    for p in paths:
        list(mabgrasp.plan_many([p], cfg, store=out))


def test_rerun_with_nothing_left_does_not_start_ray(tmp_path, nested):
    from mabgrasp.dataset.tasks import expand_paths

    out = tmp_path / "r.jsonl"
    _fill_store(expand_paths([nested]), out)
    assert len(list(read_records(out))) == 2
    r = _cli("plan", str(nested), "--out", str(out), *SMALL)
    assert r.returncode == 0, r.stderr
    assert "0 planned, 0 failed, 2 already in" in r.stdout
    assert not _ray_imported(r), "a rerun with nothing left started Ray"


def test_rerun_with_stored_failures_exits_1_until_retried(tmp_path, kimia_dir, capsys):
    from mabgrasp.cli.main import main

    def plan(*argv: str) -> tuple[int, str]:
        """``main(argv)`` in this process (Ray is checked in the first run only)."""
        capsys.readouterr()
        rc = main(list(argv))
        return rc, capsys.readouterr().out

    d = tmp_path / "mixed"
    d.mkdir()
    name = sorted(p.name for p in kimia_dir.iterdir())[0]
    shutil.copy(kimia_dir / name, d / name)
    (d / "text.png").write_text("not a png\n")
    out = tmp_path / "r.jsonl"
    _fill_store([d / name, d / "text.png"], out)
    r = _cli("plan", str(d), "--out", str(out), *SMALL)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "0 planned, 0 failed, 2 already in" in r.stdout
    assert "1 object failed in an earlier run" in r.stdout and "--retry-failed" in r.stdout
    assert not _ray_imported(r)
    # Retried: planned again (in-process, one object left), a second line appended.
    rc, text = plan("plan", str(d), "--out", str(out), "--retry-failed", *SMALL)
    assert rc == 1 and "0 planned, 1 failed, 1 already in" in text, text
    recs = [x for x in read_records(out) if x["path"].endswith("text.png")]
    assert len(recs) == 2 and all(x["status"] == "error" for x in recs)
    # The corrupt file fixed: a new file content, planned, and the rerun exits 0.
    shutil.copy(kimia_dir / name, d / "text.png")
    rc, text = plan("plan", str(d), "--out", str(out), *SMALL)
    assert rc == 0, text
    assert "1 planned, 0 failed, 1 already in" in text


def test_retry_failed_needs_out(capsys):
    from mabgrasp.cli.main import main

    assert main(["plan", "fish", "--retry-failed", *SMALL]) == 2
    assert "--out" in capsys.readouterr().err
