"""The command line's options: one set of model options, help on every option,
negative-number lists as values."""

from __future__ import annotations

import argparse
import json

import pytest

from mabgrasp.cli.main import build_parser, main


def _walk(parser: argparse.ArgumentParser, path: str):
    """(command path, action) of every option and positional of the whole tree."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _walk(sub, f"{path} {name}")
        elif not isinstance(action, argparse._HelpAction):
            yield path, action


def test_every_option_has_help():
    missing = [f"{path}: {'/'.join(a.option_strings) or a.dest}"
               for path, a in _walk(build_parser(), "mabgrasp")
               if not (a.help and a.help.strip()) or a.help == argparse.SUPPRESS]
    assert not missing, "options without a help text:\n" + "\n".join(missing)


MODEL_OPTIONS = ("--protocol", "--config", "--grasps", "--seed", "--grid", "--independent",
                 "--sigma-psi", "--sigma-y", "--sigma-phi", "--sigma-t", "--sigma-mu",
                 "--mu-mean", "--mu-low", "--mu-high", "--friction", "--pose-cov")


@pytest.mark.parametrize("command", ["plan", "evaluate", "blur", "config show"])
def test_problem_commands_take_the_model_options(command):
    parser = build_parser()
    sub = parser
    for word in command.split():
        sub = next(a for a in sub._actions
                   if isinstance(a, argparse._SubParsersAction)).choices[word]
    options = {s for a in sub._actions for s in a.option_strings}
    assert set(MODEL_OPTIONS) <= options, sorted(set(MODEL_OPTIONS) - options)


@pytest.mark.parametrize("command", [["plan", "fish"], ["evaluate", "fish"],
                                     ["blur", "fish", "out.png"], ["config", "show"]])
def test_pose_cov_list_starting_negative_is_a_value(command):
    args = build_parser().parse_args([*command, "--pose-cov", "-1,1,1", "--sigma-y", "-0.5"])
    assert args.pose_cov == ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    assert args.sigma_y == -0.5


def test_pose_cov_negative_reaches_the_model_check(capsys):
    assert main(["config", "show", "--pose-cov", "-1,1,1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mabgrasp: error: uncertainty.pose_cov must be positive semi"), err
    assert len(err.splitlines()) == 1


def test_evaluate_protocol_original_is_the_library_table(capsys):
    from mabgrasp.config.build import configured_problem
    from mabgrasp.config.resolve import resolve

    argv = ["evaluate", "fish", "--grasps", "30", "--samples", "10", "--top", "30", "--json"]
    assert main([*argv, "--protocol", "original"]) == 0
    got = json.loads(capsys.readouterr().out)
    cfg = resolve("original", overrides={"problem": {"n_grasps": 30}})
    problem = configured_problem(cfg, "fish")
    bf = problem.sampler(cfg.protocol.problem.seed,
                         crn=cfg.protocol.sampling.crn).brute_force(10)
    assert got["protocol"] == "original"
    table = {r["arm"]: r["p_f"] for r in got["top"]}
    assert table == {k: float(bf.p_f[k]) for k in range(30)}
    # The protocol matters: the stated one gives another table.
    assert main(argv) == 0
    stated = {r["arm"]: r["p_f"] for r in json.loads(capsys.readouterr().out)["top"]}
    assert stated != table


def test_evaluate_takes_the_uncertainty_flags(capsys):
    argv = ["evaluate", "fish", "--grasps", "20", "--samples", "10", "--top", "20", "--json"]
    assert main([*argv, "--sigma-psi", "0", "--sigma-y", "0", "--sigma-t", "0",
                 "--sigma-phi", "0", "--friction", "uniform", "--mu-low", "0.5",
                 "--mu-high", "0.5"]) == 0
    fixed = json.loads(capsys.readouterr().out)["top"]
    assert main(argv) == 0
    noisy = json.loads(capsys.readouterr().out)["top"]
    assert fixed != noisy


def test_config_file_with_unknown_protocol_names_the_file(tmp_path, capsys):
    toml = tmp_path / "bad.toml"
    toml.write_text('protocol = "nonsense"\n')
    for extra in ([], ["--protocol", "original"]):
        assert main(["config", "show", "--config", str(toml), *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"mabgrasp: error: {toml}: protocol:"), err
        assert "nonsense" in err and len(err.splitlines()) == 1


def test_missing_token_message_gives_a_command_line_hint():
    from ray.exceptions import AuthenticationError

    from mabgrasp.errors import AuthError
    from mabgrasp.jobs.client import Client

    client = Client.__new__(Client)  # no server: only the error translation is tested
    client._address = "http://127.0.0.1:8265"
    with pytest.raises(AuthError) as info, client.sdk_errors():
        raise AuthenticationError("no token")
    msg = str(info.value)
    assert "token=" not in msg
    assert "--state-file" in msg and "RAY_AUTH_TOKEN_PATH" in msg
