"""Configuration resolution, the TOML round trip and the CLI front end."""

from __future__ import annotations

import pytest

from mabgrasp.cli.main import main
from mabgrasp.config.resolve import load_file, resolve, to_toml
from mabgrasp.errors import ConfigError


@pytest.mark.parametrize("protocol", ["stated", "original"])
def test_round_trip(tmp_path, protocol):
    cfg = resolve(protocol, overrides={"uncertainty": {"sigma_t": 2.5},
                                       "observation": {"block": (10.0, 30.0)},
                                       "policy": {"name": "gittins", "params": {"gamma": 0.99}}})
    f = tmp_path / "c.toml"
    f.write_text(to_toml(cfg))
    back = resolve(file=f)
    assert back == cfg
    assert to_toml(back) == to_toml(cfg)


def test_precedence_flags_over_file_over_protocol(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('protocol = "original"\n[uncertainty]\nsigma_t = 2.0\n[problem]\nseed = 5\n')
    cfg = resolve(file=f)
    assert cfg.protocol.name == "original"
    assert cfg.protocol.uncertainty.sigma_t == 2.0 and cfg.protocol.problem.seed == 5
    # Untouched fields come from the protocol, not the defaults.
    assert cfg.protocol.gpis.truncation == 5.0
    cfg = resolve(file=f, overrides={"uncertainty": {"sigma_t": 3.0}})
    assert cfg.protocol.uncertainty.sigma_t == 3.0 and cfg.protocol.problem.seed == 5
    # A protocol flag wins over the file's protocol key.
    cfg = resolve("stated", file=f)
    assert cfg.protocol.name == "stated" and cfg.protocol.gpis.truncation == float("inf")
    assert cfg.protocol.uncertainty.sigma_t == 2.0
    assert resolve(default_protocol="original").protocol.name == "original"


@pytest.mark.parametrize("text, key", [
    ("[uncertainty]\nmu_low = 0.9\nmu_high = 0.5\n", "uncertainty.mu_low"),
    ("[uncertainty]\nmu_low = -0.5\n", "uncertainty.mu_low"),
    ("[uncertainty]\npose_cov = [[1, 0, 0], [0, 1, 0], [0, 0, -0.1]]\n", "uncertainty.pose_cov"),
    ("[uncertainty]\npose_cov = [1, 2]\n", "uncertainty.pose_cov"),
    ("[observation]\nfoo = 1\n", "observation.foo"),
    ("[nosuch]\na = 1\n", "nosuch"),
    ('[gpis]\nlength_scale = "long"\n', "gpis.length_scale"),
    ("[uncertainty]\nsigma_t = -1.0\n", "uncertainty.sigma_t"),
    ("[problem]\nn_grasps = 2.5\n", "problem.n_grasps"),
    ("[sampling]\ncrn = 1\n", "sampling.crn"),
    ('protocol = "paper"\n', "paper"),
    ("[stopping]\nepsilon = 1.5\n", "stopping.epsilon"),
    ("this is = not toml [", "c.toml"),
])
def test_bad_files_name_the_key(tmp_path, text, key):
    f = tmp_path / "c.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        resolve(file=f)


def test_missing_file():
    with pytest.raises(ConfigError, match="not found"):
        load_file("/nonexistent/c.toml")


def test_cli_config_show_reads_back_unchanged(tmp_path, capsys):
    assert main(["config", "show", "--protocol", "original", "--sigma-t", "2",
                 "--pose-cov", "2,1,0.05", "--friction", "uniform", "--mu-low", "0.3"]) == 0
    first = capsys.readouterr().out
    f = tmp_path / "c.toml"
    f.write_text(first)
    assert main(["config", "show", "--config", str(f)]) == 0
    assert capsys.readouterr().out == first
    assert "sigma_t = 2.0" in first and "mu_low = 0.3" in first
    assert "pose_cov = [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.05]]" in first


@pytest.mark.parametrize("argv", [
    ["config", "show", "--protocol", "paper"],
    ["plan", "fish", "--protocol", "paper"],
    ["config", "show", "--pose-cov", "1,2"],
    ["config", "show", "--sigma-psi", "-0.1"],
    ["config", "show", "--friction", "uniform", "--mu-low", "0.9", "--mu-high", "0.5"],
    ["config", "show", "--mu-low", "-0.1"],
    ["config", "show", "--pose-cov", "1,0,0,0,1,0,0,0,-1"],
    ["config", "show", "--pose-cov", "1,2,0,2,1,0,0,0,1"],
    ["plan", "fish", "--pose-cov", "1,2,0,2,1,0,0,0,1"],
    ["config", "show", "--config", "/nonexistent.toml"],
])
def test_cli_errors_exit_2_with_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        rc = main(argv)
        raise SystemExit(rc)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("mabgrasp: error:") and err.count("\n") == 1


def test_plan_pruning_takes_the_protocols_period():
    from mabgrasp.config.build import configured_policy
    from mabgrasp.config.resolve import resolve

    cfg = resolve("original", overrides={"policy": {"name": "pruning"}})
    assert configured_policy(cfg).period == 1500
    assert configured_policy(resolve("stated", overrides={"policy": {"name": "pruning"}})
                             ).period == 1000
