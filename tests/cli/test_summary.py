"""``mabgrasp results summary``: refuses what is not a store, reports unreadable
lines, counts the current line of each object and names nodes by machine."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from mabgrasp.cli.main import main
from mabgrasp.dataset.store import StoreError, summarize


def _rec(path: str, p_f: float | None, *, sha="s", node="n1", host="hostA") -> str:
    ok = p_f is not None
    return json.dumps({
        "format": 1, "path": path, "sha256": sha, "config": {}, "config_hash": "h",
        "status": "ok" if ok else "error", "result": {"p_f": p_f} if ok else None,
        "error_type": "" if ok else "ShapeError", "error": "" if ok else "corrupt",
        "wall_s": 1.0, "node": node, "host": host, "pid": 1, "finished_at": 0.0}) + "\n"


def _jpeg() -> bytes:
    img = (np.random.default_rng(0).random((64, 64)) * 255).astype(np.uint8)
    return cv2.imencode(".jpg", img)[1].tobytes()


@pytest.mark.parametrize("content", [b"garbage\nmore garbage\n", _jpeg(), b'{"a": 1}\n',
                                     b"\x00\xff\xfe binary"], ids=["text", "jpeg", "json",
                                                                   "binary"])
def test_a_file_that_is_not_a_store_is_refused(tmp_path, capsys, content):
    f = tmp_path / "x.jsonl"
    f.write_bytes(content)
    assert main(["results", "summary", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"mabgrasp: error: {f} is not a result store: no line of it is a record " \
                  "of `mabgrasp plan --out`"


def test_missing_file_is_one_line_exit_2(tmp_path, capsys):
    assert main(["results", "summary", str(tmp_path / "nope.jsonl")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mabgrasp: error: cannot read") and len(err.splitlines()) == 1


def test_unreadable_middle_lines_are_reported(tmp_path, capsys):
    f = tmp_path / "r.jsonl"
    f.write_text(_rec("/a.png", 0.4) + "not json\n" + _rec("/b.png", 0.6) + '{"x": 1}\n'
                 + _rec("/c.png", 0.5))
    s = summarize(f)
    assert s.planned == 3 and s.unreadable == (2, 4)
    assert main(["results", "summary", str(f)]) == 0
    out = capsys.readouterr().out
    assert "unreadable: 2 lines not records, skipped (line 2, 4)" in out


def test_torn_last_line_is_reported(tmp_path):
    f = tmp_path / "r.jsonl"
    f.write_text(_rec("/a.png", 0.4) + _rec("/b.png", 0.6)[:30])
    s = summarize(f)
    assert s.planned == 1 and s.torn_tail and not s.unreadable


def test_counts_the_current_line_of_each_object(tmp_path):
    f = tmp_path / "r.jsonl"
    # /a.png changed and was re-planned; /b.png failed, then was retried and planned.
    f.write_text(_rec("/a.png", 0.2, sha="old") + _rec("/b.png", None)
                 + _rec("/c.png", 0.5) + _rec("/a.png", 0.8, sha="new")
                 + _rec("/b.png", 0.6))
    s = summarize(f)
    assert (s.planned, s.failed, s.superseded) == (3, 0, 2)
    assert s.p_f_mean == pytest.approx((0.8 + 0.6 + 0.5) / 3)
    assert s.failures == ()


def test_nodes_are_machines_not_runs(tmp_path):
    f = tmp_path / "r.jsonl"
    # Two local runs on one machine: two Ray node ids, one host.
    f.write_text(_rec("/a.png", 0.2, node="run1", host="m1")
                 + _rec("/b.png", 0.3, node="run2", host="m1")
                 + _rec("/c.png", 0.3, node="run3", host="m2"))
    assert summarize(f).nodes == 2


def test_summary_of_a_real_store_has_the_host(tmp_path):
    import mabgrasp

    f = tmp_path / "r.jsonl"
    list(mabgrasp.plan_many(["fish"], n_grasps=30, max_pulls=100, grid_size=24, store=f))
    (line,) = f.read_text().splitlines()
    import socket

    assert json.loads(line)["host"] == socket.gethostname()


def test_empty_store_is_a_store(tmp_path):
    f = tmp_path / "r.jsonl"
    f.write_bytes(b"")
    assert summarize(f).planned == 0
    with pytest.raises(StoreError):
        summarize(tmp_path)
