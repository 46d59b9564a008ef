"""The experiments: the --quick smoke test and the code's qualitative result."""

import csv
from dataclasses import replace

import numpy as np
import pytest

from mabgrasp.experiments import run_experiments
from mabgrasp.experiments.study import PolicySpec


@pytest.mark.slow
def test_quick_mode_writes_sane_outputs(tmp_path):
    names = ["fig1", "fig4", "fig5", "fig6", "table1", "timing"]
    report = run_experiments(names, quick=True, out=tmp_path, seed=0, progress=False)
    text = report.read_text()
    assert "--protocol original" in text  # the experiments' default
    for section in ("Fig. 1", "Fig. 4", "Fig. 5", "Fig. 6", "Table I", "Time per iteration",
                    "Winner's curse", "P_F landscape"):
        assert section in text
    for png in ("fig1_normalized_pf.png", "fig1_normalized_pf_fresh.png", "fig4_ci_width.png",
                "fig5_grasps.png", "fig6_worst_case.png"):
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
    with open(tmp_path / "fig1_pulls_to_3pct.csv") as f:
        fig1 = {r["policy"]: r for r in csv.DictReader(f)}
    assert set(fig1) >= {"uniform", "pruning", "thompson", "gittins 0.98", "ttts", "bayes-ucb",
                         "kl-lucb", "halving", "ucb"}
    for r in fig1.values():
        assert 0 < float(r["fresh_final_norm_pf"]) <= 1
    # Uniform allocation spreads 4,000 pulls over 200 arms: no arm runs out.
    assert int(fig1["uniform"]["runs_ended_early"]) == 0
    with open(tmp_path / "landscape.csv") as f:
        land = list(csv.DictReader(f))
    assert len(land) == 3
    for r in land:
        assert 0 < float(r["best_pf"]) <= 1
        assert 1 <= int(r["within_3pct"]) <= int(r["within_10pct"]) <= 200
    with open(tmp_path / "fig4_ci_width.csv") as f:
        widths = {r["policy"]: r for r in csv.DictReader(f)}
    # The chosen grasp's interval narrows as pulls accumulate.
    for label in ("thompson", "gittins 0.98", "uniform"):
        assert float(widths[label]["t=4000"]) < float(widths[label]["t=1000"]) < 1.0
    with open(tmp_path / "table1.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12  # rotation, translation (code and text), friction; 3 levels each
    assert {r["parameter"] for r in rows} == {"rotation", "translation", "translation (text)",
                                             "friction"}
    assert all(0 < float(r["final_norm_pf"]) <= 1 for r in rows)
    assert all(float(r["final_regret"]) >= 0 for r in rows)
    with open(tmp_path / "timing.csv") as f:
        timing = list(csv.DictReader(f))
    assert {r["policy"].split()[0] for r in timing} == {"uniform", "pruning", "thompson",
                                                         "gittins"}
    for r in timing:
        dec, smp, tot = float(r["decision_ms"]), float(r["sampling_ms"]), float(r["total_ms"])
        assert 0 < dec < DECISION_BOUND_MS and smp > 0, r
        assert tot == pytest.approx(dec + smp, rel=1e-9)


#: Bound on the decision time per iteration (the policy's own cost, one pull per
#: call, K = 200). Measured 0.0002-0.33 ms here under load (Thompson's first
#: run, compilation included; experiments/out/*/timing.csv: 0.0003-0.015 ms),
#: so 1 ms is 3x the worst; the former bound, the paper's 30 ms on the total,
#: was ~200x. Sampling is the model's cost (0.05-8 ms a pull in quick mode,
#: deep live pulls build new shape grids) and is checked to add up only.
DECISION_BOUND_MS = 1.0


def test_original_thompson_beats_uniform_at_2000_pulls(kimia_dir):
    """The code's qualitative result on one small shape (K = 200, shared table),
    five policy seeds on the same table.

    At K = 200 and 2,000 pulls uniform allocation already ends within 1-2% of
    the best grasp, so the final value cannot tell Thompson sampling from a
    policy that picks arms at random (issue 26, item 5). What can: where the
    pulls go and how fast the curve rises. A random picker spends a share of
    10 / K = 0.05 of its pulls on the table's ten best grasps (binomial, sd
    0.005 at 2,000 pulls); Thompson sampling must spend at least half (0.5 is
    90 sd above the random law; measured 0.756-0.764). And the mean of the
    normalised P_F over the curve (its area, 20 checkpoints) must be strictly
    higher than uniform allocation's, seed-averaged (measured 0.967 against
    0.926). Checked against a wrong implementation by aliasing "thompson" to
    uniform allocation in the policy registry: both assertions fail."""
    from mabgrasp.experiments.paper import settings
    from mabgrasp.experiments.runs import run_seed
    from mabgrasp.experiments.setups import build_run_problem
    from mabgrasp.experiments.shared_runs import play_all, shared_table

    base = settings(True, str(kimia_dir), 0, "original")["study"]
    cfg = replace(base, n_grasps=200, horizon=2000, check_every=100,
                  policies=(PolicySpec("uniform", "uniform"),
                            PolicySpec("thompson", "thompson")))
    problem = build_run_problem("original", str(kimia_dir / "trainimage9_3.png"),
                                n_grasps=200, seed=run_seed(cfg, 0))
    _, outcomes, truth = shared_table(problem, cfg, 0)
    assert outcomes.shape == (200, 1000)
    area = {"uniform": [], "thompson": []}
    final = {"uniform": [], "thompson": []}
    for seed in range(5):
        curves = play_all(cfg, outcomes, truth, seed)
        for label in area:
            area[label].append(curves[label]["norm_pf"].mean())
            final[label].append(curves[label]["norm_pf"][-1])
        assert curves["thompson"]["top10_share"] >= 0.5, (seed, curves["thompson"]["top10_share"])
        assert curves["uniform"]["top10_share"] < 0.1
    assert np.mean(area["thompson"]) > np.mean(area["uniform"]), area
    # A Thompson choice within 2% of uniform's at the end counts as a tie.
    assert np.mean(final["thompson"]) >= np.mean(final["uniform"]) - 0.02, final


def test_unknown_protocol_is_a_one_line_error(capsys):
    from mabgrasp.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["experiment", "fig1", "--quick", "--protocol", "literal"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown protocol 'literal'" in err[0]


def test_curves_read_a_trace_backwards_never_ahead():
    # A scheme that records only at round ends (here after 250 and 500 pulls):
    # a checkpoint between two records shows the earlier one's choice, one
    # before the first record a random arm's expected value.
    from mabgrasp.experiments.curves import normalised_at

    truth = np.array([0.2, 0.4, 0.8])
    trace = {"pulls": np.array([250, 500]), "best": np.array([1, 2])}
    got = normalised_at(trace, np.array([100, 250, 300, 500, 600]), truth)
    np.testing.assert_allclose(got, [truth.mean() / 0.8, 0.5, 0.5, 1.0, 1.0])
