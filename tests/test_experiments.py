"""Smoke test of the experiments' --quick mode: files written, numbers sane."""

import csv

import numpy as np
import pytest

from mabgrasp.experiments import run_experiments


@pytest.mark.slow
def test_quick_mode_writes_sane_outputs(tmp_path):
    names = ["fig1", "fig4", "fig5", "fig6", "table1", "timing"]
    report = run_experiments(names, quick=True, out=tmp_path, seed=0, progress=False)
    text = report.read_text()
    for section in ("Fig. 1", "Fig. 4", "Fig. 5", "Fig. 6", "Table I", "Time per iteration"):
        assert section in text
    for png in ("fig1_normalized_pf.png", "fig4_ci_width.png", "fig5_grasps.png",
                "fig6_worst_case.png"):
        assert (tmp_path / png).stat().st_size > 5000
    curves = np.load(tmp_path / "fig1_curves.npz")
    grid = curves["grid"]
    assert grid[0] == 100 and grid[-1] == 4000
    for key in curves.files:
        if key == "grid":
            continue
        c = curves[key]
        assert ((c >= 0) & (c <= 1.0 + 1e-12)).all(), key
    ts = curves["thompson"].mean(axis=0)
    # Roughly monotone: the late quarter beats the first tenth.
    assert ts[-len(ts) // 4:].mean() > ts[: len(ts) // 10].mean()
    assert ts[-1] > 0.85
    with open(tmp_path / "fig4_ci_width.csv") as f:
        widths = {r["policy"]: r for r in csv.DictReader(f)}
    # The chosen grasp's interval narrows as pulls accumulate.
    for label in ("thompson", "gittins 0.98", "uniform"):
        assert float(widths[label]["t=4000"]) < float(widths[label]["t=1000"]) < 1.0
    with open(tmp_path / "table1.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 9
    assert all(0 < float(r["final_norm_pf"]) <= 1 for r in rows)
    with open(tmp_path / "timing.csv") as f:
        timing = list(csv.DictReader(f))
    assert {r["policy"].split()[0] for r in timing} == {"uniform", "pruning", "thompson",
                                                         "gittins"}
    assert all(float(r["total_ms"]) < 30 for r in timing)  # the paper's ~30 ms/iteration
