"""The documentation: the site builds strictly and the README stays short."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; move detail into docs/"


#: Lab-notebook phrases: a measured figure belongs in docs/benchmarks.md with its
#: command and the machine's size, not with the session or the load it was taken at.
DIARY = ("this session", "last session", "earlier build", "previous build", "load ~")


def test_docs_are_reference_not_diary():
    pages = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
    found = [f"{p.relative_to(ROOT)}: {phrase!r}" for p in pages
             for phrase in DIARY if phrase in p.read_text(encoding="utf-8").lower()]
    assert not found, found


@pytest.mark.skipif(importlib.util.find_spec("mkdocs") is None, reason="mkdocs not installed")
def test_docs_build_strict(tmp_path):
    # Not --quiet: mkdocs then drops warnings before --strict counts them.
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict",
         "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "WARNING" not in proc.stderr, proc.stderr
    assert (tmp_path / "site" / "api" / "planning" / "index.html").is_file()


def test_config_reference_is_current(tmp_path):
    """docs/config-fields.md is what docs/gen_config_reference.py writes today."""
    spec = importlib.util.spec_from_file_location(
        "gen_config_reference", ROOT / "docs" / "gen_config_reference.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    out = tmp_path / "config-fields.md"
    gen.main(str(out))
    current = (ROOT / "docs" / "config-fields.md").read_text(encoding="utf-8")
    assert out.read_text(encoding="utf-8") == current, (
        "docs/config-fields.md is stale: run `python docs/gen_config_reference.py`")
