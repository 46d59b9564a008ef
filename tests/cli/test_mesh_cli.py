"""``mabgrasp plan`` of a mesh file, and a dataset folder that mixes a mesh and an
image: the 3D model reached through the same command line as the planar one.

One plan runs the ``mabgrasp`` command in a fresh interpreter (its exit code,
stdout and stderr end to end); the others call :func:`mabgrasp.cli.main.main` in
this process (the same parser, dispatch and error handling) with the output
captured, and plan folders on the session's Ray instance."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mabgrasp.dataset.store import read_records

ROOT = Path(__file__).resolve().parents[2]
MESH = ["--grasps", "60", "--max-pulls", "400", "--mesh-grid", "40", "--seed", "2", "--no-progress"]


#: What main() prints on stderr the first time this process compiles a kernel.
COMPILING = "mabgrasp: compiling numba kernels once"


def _main(capsys, *argv: str) -> tuple[int, str, str]:
    """``main(argv)`` in this process: exit code, stdout and stderr (less the
    one-off compile notice, which a cached kernel does not print)."""
    from mabgrasp.cli.main import main

    capsys.readouterr()
    rc = main(list(argv))
    out, err = capsys.readouterr()
    err = "".join(ln for ln in err.splitlines(keepends=True) if not ln.startswith(COMPILING))
    return rc, out, err


def _cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mabgrasp", *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=900,
    )


@pytest.fixture()
def box_ply(tmp_path) -> Path:
    import trimesh

    path = tmp_path / "box.ply"
    trimesh.creation.box(extents=(0.04, 0.05, 0.07)).export(path)
    return path


def test_plan_a_mesh_file_gives_a_gripper_pose_in_metres(box_ply, tmp_path):
    png = tmp_path / "box.png"
    r = _cli(
        "plan",
        str(box_ply),
        *MESH,
        "--policy",
        "thompson-corr",
        "--sigma-t",
        "0.004",
        "--gripper",
        "franka",
        "--top",
        "2",
        "--plot",
        str(png),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["policy"] == "thompson-corr" and d["pulls"] == 400
    rot = np.asarray(d["rotation"])
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-9)
    assert 0 < d["width"] <= 0.08 + 1e-9  # franka's opening (m)
    assert np.abs(np.asarray(d["center"])).max() < 0.05  # inside the box's extent
    assert len(d["top"]) == 2 and png.stat().st_size > 0
    # Every one of the 60 candidates was sampled: no shortfall field, no notice.
    assert "candidates" not in d
    assert "notice" not in r.stderr


def test_mesh_flags_reach_the_mesh_section(capsys):
    rc, out, err = _main(capsys, "config", "show", "--gripper", "franka", "--shape-noise", "0",
                         "--mesh-scale", "0.5")
    assert rc == 0, err
    mesh = out.split("[mesh]")[1].split("\n[")[0]
    assert 'gripper = "franka"' in mesh and "shape_noise = 0.0" in mesh
    assert "scale = 0.5" in mesh and "n_grasps" not in mesh  # [problem]'s, once


def test_a_millimetre_mesh_is_refused_naming_the_scale_flag(tmp_path, capsys):
    import trimesh

    path = tmp_path / "mm.stl"
    trimesh.creation.box(extents=(40.0, 50.0, 70.0)).export(path)
    rc, _, err = _main(capsys, "plan", str(path), *MESH)
    assert rc == 2
    assert err.startswith("mabgrasp: error:") and "--mesh-scale" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.ray
def test_a_folder_mixing_a_mesh_and_an_image_plans_both(box_ply, tmp_path, kimia_dir,
                                                        ray_session, capsys):
    d = tmp_path / "mixed"
    d.mkdir()
    shutil.copy(box_ply, d / "box.ply")
    image = sorted(kimia_dir.iterdir())[0]
    shutil.copy(image, d / image.name)
    out = tmp_path / "out.jsonl"
    rc, _, err = _main(capsys, "plan", str(d), *MESH, "--grid", "24", "--out", str(out),
                       "--workers", "2")
    assert rc == 0, err
    rows = {Path(rec["path"]).name: rec for rec in read_records(out)}
    assert set(rows) == {"box.ply", image.name}
    assert "quaternion" in rows["box.ply"]["result"]
    assert "pixel" in rows[image.name]["result"]




@pytest.fixture()
def big_cube(tmp_path) -> Path:
    """A 120 mm cube: wider than the 85 mm opening of the default gripper on every axis."""
    import trimesh

    path = tmp_path / "big_cube.ply"
    trimesh.creation.box(extents=(0.12, 0.12, 0.12)).export(path)
    return path


def test_a_candidate_sampler_that_runs_dry_says_so(ocrtoc_dir, capsys):
    # book_holder_3 at a 40-node grid: the antipodal sampler finds fewer than
    # 200 grasps (16 when written). The JSON says how many of how many, --top
    # asking for all 200 lists exactly the sampled ones, and stderr has one notice.
    mesh = ocrtoc_dir / "book_holder_3.ply"
    argv = ["--grasps", "200", "--max-pulls", "300", "--mesh-grid", "40", "--no-progress"]
    rc, out, err = _main(capsys, "plan", str(mesh), *argv, "--top", "200", "--json")
    assert rc == 0, err
    d = json.loads(out)
    c = d["candidates"]
    assert c["requested"] == 200 and 0 < c["sampled"] < 200
    assert len(d["top"]) == c["sampled"] and 0 <= d["best_arm"] < c["sampled"]
    notices = [ln for ln in err.splitlines() if ln.startswith("mabgrasp: notice:")]
    assert notices == [
        f"mabgrasp: notice: book_holder_3: {c['sampled']} of the 200 candidate grasps "
        "requested: the candidate sampler found no more"
    ]


def test_no_candidate_grasp_is_a_one_line_error(big_cube, capsys):
    rc, _, err = _main(capsys, "plan", str(big_cube), *MESH)
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mabgrasp: error:")
    assert "no candidate grasp" in lines[0] and "85 mm opening" in lines[0]


@pytest.mark.ray
def test_a_dataset_object_without_candidates_fails_alone(box_ply, big_cube, tmp_path,
                                                         ray_session, capsys):
    d = tmp_path / "objects"
    d.mkdir()
    shutil.copy(box_ply, d / "box.ply")
    shutil.copy(big_cube, d / "big_cube.ply")
    out = tmp_path / "out.jsonl"
    rc, stdout, err = _main(capsys, "plan", str(d), *MESH, "--out", str(out), "--workers", "1")
    assert rc == 1, err
    rows = {Path(rec["path"]).name: rec for rec in read_records(out)}
    assert rows["box.ply"]["result"]["best_arm"] >= 0
    assert rows["big_cube.ply"]["result"] is None
    assert "no candidate grasp" in rows["big_cube.ply"]["error"]
    summary = stdout.strip().splitlines()[-1]
    assert summary.startswith("1 planned, 1 failed: big_cube.ply: MeshError:")
    assert "no candidate grasp" in summary


def test_the_compile_notice_estimates_a_mesh_plan_apart():
    from mabgrasp.cli.compilation import MESH_PLAN_COMPILE_S, PLAN_COMPILE_S, plan_compile_seconds
    from mabgrasp.cli.main import build_parser

    p = build_parser()
    assert MESH_PLAN_COMPILE_S > PLAN_COMPILE_S
    assert plan_compile_seconds(p.parse_args(["plan", "mug.PLY"])) == MESH_PLAN_COMPILE_S
    assert plan_compile_seconds(p.parse_args(["plan", "a.png", "b.obj"])) == MESH_PLAN_COMPILE_S
    assert plan_compile_seconds(p.parse_args(["plan", "fish"])) == PLAN_COMPILE_S
    assert plan_compile_seconds(p.parse_args(["plan", "a.png"])) == PLAN_COMPILE_S
