"""``mabgrasp plan --parallel`` plans the configured experiment, not just its policy name."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from mabgrasp.cli.main import build_parser, main

pytestmark = pytest.mark.ray

_ARGS = ["plan", "box", "--grasps", "40", "--policy", "pruning", "--max-pulls", "600",
         "--parallel", "batch", "--workers", "1", "--json", "--no-progress"]


def _cli(argv) -> tuple[int, dict | None]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(argv)
    text = out.getvalue().strip()
    return code, (json.loads(text) if text else None)


def test_parallel_plan_uses_the_configured_pruning_period(ray_session, tmp_path):
    from mabgrasp.bandits.registry import build_policy
    from mabgrasp.cli.config_cmd import resolve_args
    from mabgrasp.config.build import configured_problem
    from mabgrasp.distributed import plan_distributed

    toml = tmp_path / "prune.toml"
    toml.write_text("[experiment]\nprune_period = 50\nprune_fraction = 0.5\n")
    code, got = _cli([*_ARGS, "--config", str(toml)])
    assert code == 0

    cfg = resolve_args(build_parser().parse_args([*_ARGS, "--config", str(toml)]),
                       default_protocol="stated")
    problem = configured_problem(cfg, "box")

    def direct(period, fraction):
        pol = build_policy("pruning", {"period": period, "fraction": fraction})
        return plan_distributed(problem, pol, scheme="batch", workers=1, arms_per_round=8,
                                max_pulls=600, seed=cfg.protocol.problem.seed)

    want, default = direct(50, 0.5), direct(1000, 0.1)
    # The two periods plan differently on this seed, so the comparison can tell them apart.
    assert (default.best_arm, default.ci_low) != (want.best_arm, want.ci_low)
    assert got["best_arm"] == want.best_arm
    assert got["pulls"] == want.pulls == 600
    assert got["ci_low"] == pytest.approx(want.ci_low, abs=1e-12)


def test_parallel_plan_refuses_an_initial_sweep(capsys):
    # Checked before Ray is touched: the distributed schemes have no initial sweep.
    code = main([*_ARGS, "--init-pulls", "1"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "init_pulls = 1" in err[0] and "--parallel" in err[0]


def test_the_execution_section_of_a_file_plans_as_the_flags_do(ray_session, tmp_path):
    """``[execution]`` of a ``--config`` file is the same plan as ``--parallel``,
    ``--workers`` and ``--arms-per-round``; ``--parallel none`` brings it home."""
    toml = tmp_path / "split.toml"
    toml.write_text('[execution]\nscheme = "split"\nworkers = 1\narms_per_round = 3\n')
    base = ["plan", "box", "--grasps", "40", "--max-pulls", "600", "--json", "--no-progress"]
    code, by_file = _cli([*base, "--config", str(toml)])
    assert code == 0
    code, by_flags = _cli([*base, "--parallel", "split", "--workers", "1",
                           "--arms-per-round", "3"])
    assert code == 0
    assert by_file["extra"]["scheme"] == "split" and by_file["extra"]["arms_per_round"] == 3
    for key in ("best_arm", "p_f", "ci_low", "ci_high", "pulls"):
        assert by_file[key] == by_flags[key], key
    code, serial = _cli([*base, "--config", str(toml), "--parallel", "none"])
    assert code == 0 and "scheme" not in serial["extra"]
