"""Verification pulls: the Clopper-Pearson interval of the returned grasp from
fresh samples, its coverage under selection, and its plumbing."""

import json

import numpy as np
import pytest
from scipy import stats

from mabgrasp.bandits import BernoulliArms
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.cli.main import main
from mabgrasp.errors import ConfigError
from mabgrasp.models.outcomes import OutcomeTable
from mabgrasp.planning.planner import Planner, build_stopping, plan
from mabgrasp.planning.result import PlanResult
from mabgrasp.planning.verify import VERIFY_START, clopper_pearson, verify


@pytest.mark.parametrize("s,n", [(0, 10), (10, 10), (3, 17), (480, 500), (1, 2000)])
def test_clopper_pearson_matches_scipys_exact_binomial_interval(s, n):
    ref = stats.binomtest(s, n).proportion_ci(confidence_level=0.95, method="exact")
    lo, hi = clopper_pearson(s, n, 0.95)
    assert lo == pytest.approx(ref.low, abs=1e-12) and hi == pytest.approx(ref.high, abs=1e-12)


def test_clopper_pearson_closed_forms_at_the_ends():
    # s = 0: the upper bound solves (1 - p)^n = a/2; s = n: p^n = a/2.
    assert clopper_pearson(0, 10)[1] == pytest.approx(1 - 0.025 ** 0.1, rel=1e-12)
    assert clopper_pearson(10, 10)[0] == pytest.approx(0.025 ** 0.1, rel=1e-12)


@pytest.mark.parametrize("args", [(5, 4), (-1, 4), (1, 0), (1, 3, 1.0), (1, 3, float("nan"))])
def test_clopper_pearson_rejects_bad_arguments(args):
    with pytest.raises(ConfigError):
        clopper_pearson(*args)


def test_the_chosen_arm_is_covered_by_fresh_samples_not_by_its_own():
    # The winner's curse, made plain: 40 arms of equal mean 0.6, 100 pulls each,
    # the arm with the best posterior mean chosen. Its own 95% interval covers
    # 0.6 far less often than 95%; 500 fresh samples cover it at >= 95% (the
    # exact interval is conservative). 300 seeded trials: a binomial s.e. of
    # 0.013 at 0.95, so the 0.92 bound is 2.3 s.e. below the level.
    p, k, n, trials = 0.6, 40, 100, 300
    own = fresh = 0
    for t in range(trials):
        arms = BernoulliArms(np.full(k, p), seed=t)
        post = BetaPosterior(k)
        for a in range(k):
            post.update(np.full(n, a), arms.pull(np.full(n, a), np.arange(n)))
        best = int(np.argmax(post.mean()))
        lo, hi = post.interval(best)
        own += lo <= p <= hi
        v = verify(arms, best, 500)
        fresh += v.ci_low <= p <= v.ci_high
    assert own / trials < 0.6
    assert fresh / trials >= 0.92


def test_planner_attaches_a_verification_of_the_returned_arm():
    arms = BernoulliArms(np.linspace(0.1, 0.9, 30), seed=4)
    runs = [Planner(arms, "thompson", build_stopping(2000), seed=1, verify_pulls=400).run()
            for _ in range(2)]
    r = runs[0]
    v = r.verified
    assert r.pulls == 2000 and v.arm == r.best_arm and v.pulls == 400
    assert v.start == VERIFY_START and v.ci_low <= v.p_f <= v.ci_high
    expect = arms.pull(np.full(400, r.best_arm), VERIFY_START + np.arange(400)).sum()
    assert v.successes == expect
    assert runs[1].verified == v
    assert PlanResult.from_dict(json.loads(r.to_json())).verified == v
    off = Planner(arms, "thompson", build_stopping(2000), seed=1).run()
    assert off.verified is None and off.best_arm == r.best_arm


def test_a_replayed_table_cannot_be_verified():
    table = OutcomeTable(np.ones((5, 20), dtype=bool))
    planner = Planner(table, "thompson", build_stopping(50), verify_pulls=10)
    with pytest.raises(ConfigError, match="fresh samples"):
        planner.run()


def test_cli_verify_flag(capsys):
    assert main(["plan", "ellipse", "--grasps", "100", "--max-pulls", "600", "--seed", "2",
                 "--verify", "300", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["pulls"] == 600 and d["verified"]["pulls"] == 300
    assert d["verified"]["arm"] == d["best_arm"]
    same = plan("ellipse", n_grasps=100, max_pulls=600, seed=2, verify_pulls=300)
    assert same.verified.successes == d["verified"]["successes"]
    assert main(["plan", "ellipse", "--grasps", "100", "--max-pulls", "600",
                 "--verify", "300"]) == 0
    assert "verified P_F" in capsys.readouterr().out


def test_cli_rejects_a_negative_verify(capsys):
    assert main(["plan", "ellipse", "--verify", "-3"]) == 2
    err = capsys.readouterr().err
    assert "verify_pulls" in err and len(err.strip().splitlines()) == 1
