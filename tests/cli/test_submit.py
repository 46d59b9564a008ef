"""``mabgrasp submit`` refuses a SHAPE that is neither here nor built in, before
any connection to a cluster."""

from __future__ import annotations

import pytest

from mabgrasp.cli.main import main
from mabgrasp.errors import ShapeError


def test_submit_of_a_missing_file_is_refused_before_submitting(tmp_path, capsys):
    missing = tmp_path / "nope.png"
    # Nothing listens on port 1: reaching the cluster would be "cannot reach".
    assert main(["submit", "--address", "http://127.0.0.1:1", "--", "plan", str(missing)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"mabgrasp: error: '{missing}' is neither a file or folder here"), err
    assert "cannot reach" not in err and len(err.splitlines()) == 1


def test_parse_plan_argv_refuses_a_missing_file_keeps_builtins(tmp_path):
    from mabgrasp.jobs.request import parse_plan_argv

    with pytest.raises(ShapeError, match="nope.png"):
        parse_plan_argv([str(tmp_path / "nope.png"), "--grasps", "10"])
    assert parse_plan_argv(["fish", "--grasps", "10"]).shape == "fish"
    img = tmp_path / "x.png"
    img.write_bytes(b"")
    assert parse_plan_argv([str(img)]).shape == str(img)


def test_submit_refuses_retry_failed():
    from mabgrasp.errors import ConfigError
    from mabgrasp.jobs.request import parse_plan_argv

    with pytest.raises(ConfigError, match="--retry-failed"):
        parse_plan_argv(["fish", "--retry-failed"])
