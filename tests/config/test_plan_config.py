"""``mabgrasp.plan(..., config=...)``: the answer of ``mabgrasp plan --config``."""

from __future__ import annotations

import json

import pytest

import mabgrasp
from mabgrasp.cli.main import main
from mabgrasp.config.resolve import resolve
from mabgrasp.errors import ConfigError

#: Nothing at its default, so an answer built from keywords (or another
#: protocol) differs: K, grid, seed, policy and its parameter, budget, rule.
CONFIG = """
[problem]
n_grasps = 40
grid_size = 24
seed = 3

[policy]
name = "ttts"

[policy.params]
beta = 0.4

[stopping]
max_pulls = 700
epsilon = 0.2
"""

SAME = ("best_arm", "p_f", "ci_low", "ci_high", "pulls", "policy", "stop_reason")


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("plan_config") / "my.toml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def cli_answer(config_file):
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["plan", "fish", "--config", str(config_file), "--json",
                     "--no-progress"]) == 0
    return json.loads(out.getvalue())


@pytest.mark.parametrize("given", ["path", "str", "resolved"])
def test_plan_from_a_config_gives_the_cli_answer(config_file, cli_answer, given):
    config = {"path": config_file, "str": str(config_file),
              "resolved": resolve(None, config_file)}[given]
    r = mabgrasp.plan("fish", config=config)
    assert {k: getattr(r, k) for k in SAME} == {k: cli_answer[k] for k in SAME}
    assert r.policy == "ttts" and r.pulls <= 700 and r.seed == 3


def test_plan_from_keywords_is_unchanged():
    # The keyword path is planning.planner.plan itself.
    from mabgrasp.planning.planner import plan as plan_keywords

    a = mabgrasp.plan("fish", "uniform", n_grasps=30, grid_size=24, max_pulls=300, seed=1)
    b = plan_keywords("fish", "uniform", n_grasps=30, grid_size=24, max_pulls=300, seed=1)
    assert (a.best_arm, a.p_f, a.pulls, a.policy) == (b.best_arm, b.p_f, b.pulls, b.policy)


@pytest.mark.parametrize("kw, named", [
    ({"max_pulls": 100}, "max_pulls (stopping.max_pulls)"),
    ({"seed": 1, "grid_size": 30}, "grid_size (problem.grid_size), seed (problem.seed)"),
    ({"policy": "uniform"}, "policy (policy.name)"),
    ({"check_every": 5}, "check_every"),
])
def test_a_config_with_keywords_is_a_one_line_config_error(config_file, kw, named):
    with pytest.raises(ConfigError, match="config=") as info:
        mabgrasp.plan("fish", config=config_file, **kw)
    assert named in str(info.value) and "\n" not in str(info.value)


def test_a_config_that_is_not_one_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="TOML file or a ResolvedConfig"):
        mabgrasp.plan("fish", config={"stopping": {"max_pulls": 10}})
    with pytest.raises(ConfigError, match="config file not found"):
        mabgrasp.plan("fish", config=tmp_path / "missing.toml")
