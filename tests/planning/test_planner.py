import json

import numpy as np
import pytest

from mabgrasp.cli.main import main
from mabgrasp.planning.planner import Planner, PlanResult, assign_pull_indices, build_stopping, plan


def test_assign_pull_indices():
    counts = np.array([0, 5, 0])
    j = assign_pull_indices(counts, np.array([1, 0, 1, 1, 2]))
    assert j.tolist() == [5, 0, 6, 7, 0]
    assert counts.tolist() == [1, 8, 1]


def test_same_seed_same_plan(fish_problem):
    a = Planner(fish_problem.sampler(3), "thompson", build_stopping(1500), seed=3).run()
    b = Planner(fish_problem.sampler(3), "thompson", build_stopping(1500), seed=3).run()
    assert a.best_arm == b.best_arm and a.p_f == b.p_f
    assert np.array_equal(a.trace["best"], b.trace["best"])
    assert a.grasp is not None and len(a.grasp["j1"]) == 2
    assert a.sampling_s > 0 and a.decision_s > 0


def test_plan_result_round_trip(fish_problem):
    r = Planner(fish_problem.sampler(0), "uniform", build_stopping(500), seed=0).run()
    d = json.loads(r.to_json(trace=True))
    back = PlanResult.from_dict(d)
    assert back.best_arm == r.best_arm and back.grasp == r.grasp
    assert np.array_equal(back.trace["pulls"], r.trace["pulls"])


def test_plan_api_on_builtin_shape():
    """The ordering invariants, and the answer against brute force (issue 26,
    item 8): 1,000 fresh samples of every grasp, from a pull block the plan
    never reaches. The chosen grasp's P_F must be within 10% of the best's
    (measured 0.656 against 0.685, the 4th of 100; the median grasp: 0.326)
    and inside the reported interval. Checked by a recommendation of the
    lowest posterior mean instead of the highest: it fails."""
    from mabgrasp.planning.planner import as_problem

    r = plan("box", policy="thompson", n_grasps=100, max_pulls=800, seed=1)
    assert r.pulls == 800 and 0 <= r.ci_low <= r.p_f <= r.ci_high <= 1
    assert r.trace["pulls"][-1] == 800
    sampler = as_problem("box", n_grasps=100, seed=1).sampler(1)
    n = 1000
    arms = np.repeat(np.arange(100), n)
    truth = sampler.pull(arms, np.tile(np.arange(n) + (1 << 30), 100)).reshape(100, n).mean(1)
    assert truth[r.best_arm] >= 0.9 * truth.max(), (truth[r.best_arm], truth.max())
    assert r.ci_low <= truth[r.best_arm] <= r.ci_high


def test_cli_plan_json(capsys, tmp_path):
    png = tmp_path / "grasp.png"
    rc = main(["plan", "ellipse", "--grasps", "100", "--max-pulls", "600", "--seed", "2",
               "--json", "--plot", str(png)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("j1", "j2", "contacts", "p_f", "ci_low", "ci_high", "pulls", "policy", "seed",
                "wall_s"):
        assert key in d
    assert d["pulls"] == 600 and d["policy"] == "thompson" and d["seed"] == 2
    assert png.stat().st_size > 1000
    again = plan("ellipse", n_grasps=100, max_pulls=600, seed=2)
    assert again.best_arm == d["best_arm"]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["plan", "box", "--policy", "softmax"], "invalid choice"),
        (["plan", "box", "--epsilon", "1.5"], "(0, 1)"),
        (["plan", "box", "--max-pulls", "0"], ">= 1"),
        (["plan", "no-such-shape"], "neither a built-in"),
        (["plan", "box", "--grid", "4"], "grid_size"),
    ],
)
def test_cli_bad_input_exit_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        rc = main(argv)
        raise SystemExit(rc)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("n", [1, 7, 600, 30_000])
def test_assign_pull_indices_numbers_each_arms_occurrences_in_order(n):
    rng = np.random.default_rng(n)
    counts = rng.integers(0, 50, size=1000)
    arms = rng.integers(0, 1000, size=n)
    expect, c_ref = [], counts.copy()
    for k in arms:
        expect.append(c_ref[k])
        c_ref[k] += 1
    got = assign_pull_indices(counts, arms)
    np.testing.assert_array_equal(got, expect)
    np.testing.assert_array_equal(counts, c_ref)
