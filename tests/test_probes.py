"""The bad-input and fault probe's failures, each fixed (issue 14)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numba
import numpy as np
import pytest

import mabgrasp
from mabgrasp.cli.main import main
from mabgrasp.errors import ConfigError, DatasetError, ShapeError
from mabgrasp.planar.memory import check_problem_fits, problem_bytes
from mabgrasp.planar.shapes import binarize, read_image
from mabgrasp.rng import check_seed

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "mabgrasp", *args], capture_output=True,
                          text=True, timeout=300, env=env, **kwargs)


# --------------------------------------------------------------------------- memory


def test_memory_estimate_refuses_what_does_not_fit():
    # --grid 200: (200, 200, 200, 200) float64 arrays, 12.8 GB each.
    with pytest.raises(ConfigError, match=r"grid 200 needs ~89\.6 GB.*12\.8 GB a copy"):
        check_problem_fits(200, 1000, available=24 * 10**9)
    with pytest.raises(ConfigError, match=r"1000000000 grasps need ~160\.\d GB"):
        check_problem_fits(40, 10**9, available=24 * 10**9)
    check_problem_fits(40, 1000, available=24 * 10**9)  # the default problem: ~150 MB
    assert problem_bytes(40, 1000) < 200e6


def test_cli_grid_200_is_a_one_line_error(capsys):
    # Refused before anything is allocated (the machine has far less than 90 GB).
    assert main(["plan", "fish", "--grid", "200"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mabgrasp: error: grid 200 needs")


# --------------------------------------------------------------------------- seeds


@pytest.mark.parametrize("seed", [2**64, 2**64 + 1, 2**70, -1])
def test_seeds_the_generators_cannot_represent_are_refused(seed):
    # 2**64 + 1 used to plan exactly like 1, and 2**70 like 0.
    with pytest.raises(ConfigError, match="seed"):
        check_seed(seed)
    with pytest.raises(ConfigError, match="seed"):
        mabgrasp.plan("disc", n_grasps=5, max_pulls=10, seed=seed)
    assert main(["plan", "disc", "--seed", str(seed), "--grasps", "5"]) == 2


def test_largest_seed_is_accepted():
    assert check_seed(2**64 - 1) == 2**64 - 1
    assert check_seed(np.uint32(7)) == 7


# --------------------------------------------------------------------------- images


def test_rgba_shape_in_the_alpha_channel(tmp_path):
    rgba = np.zeros((120, 160, 4), np.uint8)
    rgba[..., :3] = (30, 60, 90)          # one colour everywhere
    rgba[30:90, 40:130, 3] = 255          # the shape is in alpha only
    path = tmp_path / "cutout.png"
    cv2.imwrite(str(path), rgba)
    mask = binarize(read_image(path))
    assert mask.sum() == 60 * 90 and mask[30:90, 40:130].all()
    shape = mabgrasp.load_shape(path)
    assert shape.mask.any()
    # An RGBA image with colour in it is still read through its grey levels.
    rgba[..., :3] = 0
    rgba[10:40, 10:40, :3] = 255
    rgba[..., 3] = 255
    cv2.imwrite(str(path), rgba)
    assert binarize(read_image(path))[10:40, 10:40].all()


def test_folder_errors_say_what_the_folder_is(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DatasetError, match="no image files in"):
        mabgrasp.plan(empty)
    full = tmp_path / "full"
    full.mkdir()
    img = np.zeros((40, 40), np.uint8)
    img[10:30, 10:30] = 255
    cv2.imwrite(str(full / "a.png"), img)
    with pytest.raises(ShapeError, match="is a folder of 1 images, not one shape"):
        mabgrasp.plan(full)


# --------------------------------------------------------------------------- CLI


def test_closed_stdout_ends_quietly():
    # As `mabgrasp plan ... --json | head -c 0`: the reader is gone before the write.
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    p = subprocess.Popen([sys.executable, "-m", "mabgrasp", "plan", "disc", "--grasps", "20",
                          "--max-pulls", "50", "--json"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=300) == 141
    assert "Traceback" not in err and "BrokenPipeError" not in err, err


def test_python_dash_m_mabgrasp_runs_the_cli():
    r = _cli("shapes")
    assert r.returncode == 0 and "fish" in r.stdout.split()


# --------------------------------------------------------------------------- compilation


def test_compile_notice_before_a_compile_only(capsys):
    from mabgrasp.cli.compilation import compile_notice

    @numba.njit  # not cached: compiles in this test
    def add_one(x):
        return x + 1

    with compile_notice(7):
        assert add_one(1) == 2
        assert add_one(2) == 3  # already compiled: no second line
    err = capsys.readouterr().err.splitlines()
    assert err == ["mabgrasp: compiling numba kernels once, ~7 s (cached for later runs)"]
    with compile_notice(7):
        assert add_one(3) == 4
    assert capsys.readouterr().err == ""


def test_unwritable_package_dir_caches_per_user(tmp_path):
    # A package whose __pycache__ cannot be created (here a file is in the way;
    # as root, permissions would not stop numba): numba's own locator chain then
    # caches in $XDG_CACHE_HOME/numba, so the second process compiles nothing.
    pkg = tmp_path / "ro"
    shutil.copytree(ROOT / "mabgrasp", pkg / "mabgrasp",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for d in [pkg / "mabgrasp", *[p for p in (pkg / "mabgrasp").rglob("*") if p.is_dir()]]:
        (d / "__pycache__").write_text("not a directory")
    cache = tmp_path / "xdg"
    env = {**os.environ, "PYTHONPATH": str(pkg), "XDG_CACHE_HOME": str(cache),
           "NUMBA_DEBUG_CACHE": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    code = ("import numpy as np; from mabgrasp.planning.planner import assign_pull_indices; "
            "print(assign_pull_indices(np.zeros(3, np.int64), np.array([0, 0, 2])))")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           env=env, timeout=300, cwd=tmp_path) for _ in range(2)]
    for r in runs:
        assert r.returncode == 0, r.stderr[-2000:]
        assert "[0 1 0]" in r.stdout
    assert "data saved" in runs[0].stdout and str(cache / "numba") in runs[0].stdout
    assert "data loaded" in runs[1].stdout and "data saved" not in runs[1].stdout
    assert list((cache / "numba").rglob("*.nbi"))


# --------------------------------------------------------------------------- Gittins


def test_gittins_build_time_is_said_up_front(tmp_path):
    from mabgrasp.bandits.gittins.cache import build_notice
    from mabgrasp.bandits.gittins.params import build_seconds

    assert build_seconds(0.9999) > 60 * build_seconds(0.99)
    msg = build_notice(0.9999, cache_dir=tmp_path)
    assert msg is not None and "gamma 0.9999" in msg and "min" in msg
    assert build_notice(0.9, 10, cache_dir=tmp_path) is None  # fast: nothing to say


def test_slow_gittins_builds_show_a_bar_by_default(tmp_path, monkeypatch, capsys):
    from mabgrasp.bandits.gittins import cache

    monkeypatch.setattr(cache, "SLOW_BUILD_S", 0.0)  # every build counts as slow
    cache.load_table(0.9, 8, cache_dir=tmp_path)
    err = capsys.readouterr().err
    assert "Gittins gamma=0.9" in err and "rate" in err
    monkeypatch.setattr(cache, "SLOW_BUILD_S", 1e9)
    cache.load_table(0.91, 8, cache_dir=tmp_path)
    assert "Gittins" not in capsys.readouterr().err
