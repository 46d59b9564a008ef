"""The outside test model (``tests/plugins/mabgrasp_toy.py``) on both Ray schemes and as
a dataset, through the grasp-model contract alone (see ``tests/models/test_contract.py``)."""

from __future__ import annotations

import pytest

from mabgrasp.config.resolve import resolve
from mabgrasp.models.registry import build_model

K, BEST = 60, 23


@pytest.fixture()
def toy_file(toy_model_file):
    return toy_model_file("ring", K, BEST, seed=4)


def _near_best(arm: int, best: int = BEST) -> bool:
    return min(abs(arm - best), K - abs(arm - best)) <= 2


@pytest.mark.ray
@pytest.mark.parametrize("scheme", ["batch", "split"])
def test_outside_model_plans_in_both_ray_schemes(ray_session, toy_file, scheme):
    from mabgrasp.distributed import plan_distributed

    model = build_model(toy_file, resolve("stated"))
    results = [plan_distributed(model, "thompson", scheme=scheme, workers=w,
                                arms_per_round=2 if scheme == "split" else 8,
                                max_pulls=3000, seed=5) for w in (1, 2)]
    assert _near_best(results[0].best_arm), results[0].best_arm
    assert results[0].grasp == model.grasp(results[0].best_arm)
    # Same seed, same answer on any worker count.
    assert results[0].best_arm == results[1].best_arm
    assert results[0].p_f == results[1].p_f


@pytest.mark.ray
def test_outside_model_plans_as_a_dataset(ray_session, toy_model_file):
    from mabgrasp import plan_many

    paths = [str(toy_model_file(f"ring{i}", K, best, seed=i)) for i, best in enumerate((5, 40))]
    outcomes = sorted(plan_many(paths, policy="thompson", max_pulls=3000, workers=2),
                      key=lambda o: o.task.index)
    assert [o.error for o in outcomes] == ["", ""]
    for o, best in zip(outcomes, (5, 40), strict=True):
        assert _near_best(o.result["best_arm"], best), o.result["best_arm"]
        assert "center" in o.result and "axis" in o.result
