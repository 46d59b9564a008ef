"""The grasp-model contract: a model written outside mabgrasp plans on every path.

The toy model (``tests/plugins/mabgrasp_toy.py``) is found through its entry
point and used only through :class:`~mabgrasp.models.contract.GraspModel`. Its
best arm is planted with a clear margin (P_F 0.85 against <= 0.6 beyond the
nearest neighbours), so each path must find it or a neighbour within two arms.
"""

from __future__ import annotations

import numpy as np
import pytest

from mabgrasp.config.resolve import resolve
from mabgrasp.errors import ConfigError
from mabgrasp.models.contract import ArmFeatures, GraspModel, model_of
from mabgrasp.models.registry import build_model, model_kind

K, BEST = 60, 23


@pytest.fixture()
def toy_file(toy_model_file):
    return toy_model_file("ring", K, BEST, seed=4)


def _near_best(arm: int, best: int = BEST) -> bool:
    return min(abs(arm - best), K - abs(arm - best)) <= 2


def test_registry_routes_files_by_kind(toy_file):
    assert model_kind(toy_file) == "toy"
    assert model_kind("part.PLY") == "mesh"
    assert model_kind("fish") == "planar"
    model = build_model(toy_file, resolve("stated"))
    assert isinstance(model, GraspModel) and model.kind == "toy"
    assert type(model).__module__ == "mabgrasp_toy"  # not a mabgrasp module
    with pytest.raises(ConfigError, match="no grasp model of kind 'nope'"):
        build_model(toy_file, resolve("stated"), kind="nope")


def test_planar_problem_is_a_grasp_model(fish_problem):
    assert isinstance(fish_problem, GraspModel) and fish_problem.kind == "planar"
    f = fish_problem.features()
    np.testing.assert_array_equal(f.angles(), fish_problem.candidates.angles)
    np.testing.assert_allclose(np.linalg.norm(f.axes, axis=1), 1.0)
    assert model_of(fish_problem.sampler(0)) is fish_problem
    g = fish_problem.grasp(0)
    assert set(g) == {"j1", "j2", "contacts"}
    # The fingerprint follows what the rewards read: another seed's GPIS differs.
    assert fish_problem.fingerprint() == fish_problem.fingerprint()
    from mabgrasp.planar.problem import build_problem
    from mabgrasp.planar.shapes import builtin_shape

    other = build_problem(builtin_shape("fish"), n_grasps=200, seed=2)
    assert other.fingerprint() != fish_problem.fingerprint()


def test_arm_features_validate():
    with pytest.raises(ConfigError, match="unit vectors"):
        ArmFeatures(np.zeros((3, 2)), np.ones((3, 2)))
    with pytest.raises(ConfigError, match="both be"):
        ArmFeatures(np.zeros((3, 2)), np.ones((3, 3)) / np.sqrt(3))
    with pytest.raises(ConfigError, match="planar grasps only"):
        ArmFeatures(np.zeros((2, 3)), np.eye(3)[:2], "m").angles()


def test_outside_model_plans_serially(toy_file):
    from mabgrasp.config.build import plan_configured
    from mabgrasp.planning.output import plan_json

    cfg = resolve("stated", overrides={"stopping": {"max_pulls": 3000}})
    model, result, posterior = plan_configured(cfg, str(toy_file))
    assert _near_best(result.best_arm), result.best_arm
    assert result.grasp == model.grasp(result.best_arm)
    d = plan_json(model, result, posterior, top=3)
    assert d["center"] == model.grasp(result.best_arm)["center"]
    assert [row["arm"] for row in d["top"]][0] == result.best_arm


def test_outside_model_correlated_policy_reads_its_features(toy_file):
    from mabgrasp.config.build import plan_configured

    cfg = resolve("stated", overrides={"stopping": {"max_pulls": 2000},
                                       "policy": {"name": "thompson-corr"}})
    _, result, _ = plan_configured(cfg, str(toy_file))
    assert _near_best(result.best_arm), result.best_arm


def test_outside_models_result_reads_back_with_its_own_grasp(toy_file):
    """What ``plan --json`` prints (the jobs client's and the store's input) reads
    back as the same result, the model's own grasp keys included: reading only
    the planar ``j1, j2, contacts`` refused a toy (or mesh) grasp."""
    import json

    from mabgrasp.config.build import plan_configured
    from mabgrasp.jobs.logs import _plan_result
    from mabgrasp.planning.output import plan_json
    from mabgrasp.planning.result import PlanResult

    cfg = resolve("stated", overrides={"stopping": {"max_pulls": 500}})
    model, result, posterior = plan_configured(cfg, str(toy_file))
    printed = json.loads(json.dumps({**plan_json(model, result, posterior), "shape": "ring"}))
    back = _plan_result(printed)
    assert back.grasp == model.grasp(result.best_arm) == result.grasp
    assert back.to_dict() == {**PlanResult.from_dict(result.to_dict()).to_dict(),
                              "extra": {"schema": printed["schema"], "shape": "ring"}}


def test_outside_models_grasp_is_printed_as_it_gives_it(toy_file, capsys):
    from mabgrasp.cli.main import main

    assert main(["plan", str(toy_file), "--max-pulls", "300", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "grasp center [" in out and "axis [" in out, out
    assert "jaws" not in out, "the planar form of a model without jaws"
