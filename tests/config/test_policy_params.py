"""A policy's parameters come from its own constructor, on every front end.

``[policy.params]`` in TOML, ``--policy-param KEY=VALUE`` on the command line,
``policy_params=`` of :func:`mabgrasp.plan` and :class:`PlanConfig` all bind to
the policy class's ``__init__`` (:func:`mabgrasp.bandits.registry.check_policy_params`),
so a new parameter of a policy needs no line outside the policy's file: the
tests below give a registered policy a parameter no front end names and follow
it through each of them.
"""

from __future__ import annotations

import pytest

from mabgrasp.bandits import registry
from mabgrasp.bandits.policies import UniformAllocation
from mabgrasp.cli.config_cmd import resolve_args
from mabgrasp.cli.main import build_parser, main
from mabgrasp.config.build import configured_policy
from mabgrasp.config.resolve import resolve, to_toml
from mabgrasp.dataset.tasks import PlanConfig
from mabgrasp.errors import ConfigError

#: Every ZetaUniform built, so a test sees what a front end constructed.
BUILT: list = []


class ZetaUniform(UniformAllocation):
    """Uniform allocation with a parameter that no front end knows of."""

    def __init__(self, zeta: float = 0.5) -> None:
        if not 0.0 < zeta < 1.0:
            raise ConfigError(f"zeta must be in (0, 1), got {zeta!r}")
        self.zeta = float(zeta)
        BUILT.append(self)


@pytest.fixture()
def zeta_policy(monkeypatch):
    """The registry's ``uniform`` is :class:`ZetaUniform` (one registry line)."""
    monkeypatch.setitem(registry._POLICIES, "uniform", (__name__, "ZetaUniform"))
    BUILT.clear()
    return ZetaUniform


def _args(*argv: str):
    return build_parser().parse_args(["plan", "disc", *argv])


def test_a_new_parameter_reaches_every_front_end(zeta_policy, tmp_path, toy_model_file):
    # TOML
    f = tmp_path / "z.toml"
    f.write_text('[policy]\nname = "uniform"\n[policy.params]\nzeta = 0.25\n')
    cfg = resolve(file=f)
    assert cfg.policy.params == (("zeta", 0.25),)
    assert configured_policy(cfg).zeta == 0.25
    # config show's round trip
    back = tmp_path / "back.toml"
    back.write_text(to_toml(cfg))
    assert resolve(file=back) == cfg
    assert "# uniform takes: zeta = 0.5" in to_toml(cfg)
    # The command line, over the file
    cfg = resolve_args(_args("--config", str(f), "--policy-param", "zeta=0.75"))
    assert configured_policy(cfg).zeta == 0.75
    # A dataset's plan config, and its store key
    pc = PlanConfig.from_resolved(cfg)
    assert pc.policy_params == (("zeta", 0.75),)
    assert configured_policy(pc.resolved()).zeta == 0.75
    assert PlanConfig(policy="uniform", policy_params={"zeta": 0.75}).hash() == pc.hash()
    # The library call
    import mabgrasp
    from mabgrasp.models.registry import build_model

    model = build_model(toy_model_file("ring", 12, 3))
    with pytest.raises(ConfigError, match="zeta must be in"):
        mabgrasp.plan(model, "uniform", max_pulls=50, policy_params={"zeta": 2.0})
    BUILT.clear()
    mabgrasp.plan(model, "uniform", max_pulls=50, policy_params={"zeta": 0.125})
    assert [p.zeta for p in BUILT] == [0.125, 0.125]  # checked, then built
    # The experiments' policy specs
    from mabgrasp.experiments.study import PolicySpec

    assert PolicySpec("z", "uniform", (("zeta", 0.2),)).make().zeta == 0.2
    with pytest.raises(ConfigError, match="unknown parameter eta: policy 'uniform' takes zeta"):
        PolicySpec("z", "uniform", (("eta", 0.2),))


def test_a_changed_parameter_is_a_changed_store_key(zeta_policy, monkeypatch):
    base = PlanConfig(policy="uniform", n_grasps=30, max_pulls=120)
    changed = PlanConfig(policy="uniform", policy_params={"zeta": 0.3}, n_grasps=30, max_pulls=120)
    explicit = PlanConfig(policy="uniform", policy_params={"zeta": 0.5}, n_grasps=30, max_pulls=120)
    assert changed.hash() != base.hash()
    assert explicit.hash() == base.hash(), "the explicit default is the default"
    # A changed default of the constructor is a changed key too.
    h = base.hash()
    monkeypatch.setattr(ZetaUniform.__init__, "__defaults__", (0.4,))
    assert PlanConfig(policy="uniform", n_grasps=30, max_pulls=120).hash() != h


@pytest.mark.parametrize(
    "argv,message",
    [
        (
            ["--policy", "gittins", "--policy-param", "gama=0.99"],
            "unknown parameter gama: policy 'gittins' takes gamma=0.98",
        ),
        (
            ["--policy", "gittins", "--policy-param", "gamma=1.5"],
            "policy 'gittins': gamma must be a number in (0, 1), got 1.5",
        ),
        (
            ["--policy", "thompson", "--policy-param", "gamma=0.9"],
            "policy 'thompson' takes no parameters",
        ),
        (["--policy-param", "gamma"], "expected KEY=VALUE"),
    ],
)
def test_a_bad_parameter_is_one_line_and_exit_2(argv, message, capsys):
    try:
        code = main(["config", "show", *argv])
    except SystemExit as exc:  # argparse's own refusal (a malformed KEY=VALUE)
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mabgrasp: error:"), err
    assert message in err, err


def test_values_are_toml_and_a_new_policy_starts_without_the_old_ones(tmp_path):
    cfg = resolve_args(
        _args(
            "--policy",
            "ttts-corr",
            "--policy-param",
            "recommend=lcb",
            "--policy-param",
            'split="angle"',
            "--policy-param",
            "beta=0.25",
        )
    )
    assert dict(cfg.policy.params) == {"recommend": "lcb", "split": "angle", "beta": 0.25}
    f = tmp_path / "g.toml"
    f.write_text('[policy]\nname = "gittins"\n[policy.params]\ngamma = 0.99\n')
    # --policy names another policy: the file's gittins parameters are not its own.
    cfg = resolve_args(_args("--config", str(f), "--policy", "ucb"))
    assert cfg.policy.params == ()
    with pytest.raises(ConfigError, match="policy.params.gamma must be a TOML value"):
        resolve(overrides={"policy": {"name": "gittins", "params": {"gamma": object()}}})


def test_pruning_takes_the_protocol_unless_its_parameter_is_given():
    original = resolve("original", overrides={"policy": {"name": "pruning"}})
    assert (configured_policy(original).period, configured_policy(original).fraction) == (1500, 0.1)
    given = resolve(
        "original", overrides={"policy": {"name": "pruning", "params": {"period": 200}}}
    )
    assert (configured_policy(given).period, configured_policy(given).fraction) == (200, 0.1)
    # The protocol's period is in the store key through the policy's parameters.
    a = PlanConfig.from_resolved(original)
    b = PlanConfig.from_resolved(given)
    assert a.hash() != b.hash()
    same = resolve(
        "original", overrides={"policy": {"name": "pruning", "params": {"period": 1500}}}
    )
    assert PlanConfig.from_resolved(same).hash() == a.hash()


def test_the_execution_scheme_is_part_of_the_spec_but_not_of_a_datasets_key(tmp_path):
    """``[execution]`` (``--parallel``, ``--workers``, ``--arms-per-round``) says where
    one object's plan runs; a dataset plans each object serially, so its store key
    does not move with it (``--workers`` there is the objects at once)."""
    f = tmp_path / "e.toml"
    f.write_text('[execution]\nscheme = "split"\nworkers = 3\n')
    cfg = resolve_args(_args("--config", str(f)))
    assert (cfg.execution.scheme, cfg.execution.workers, cfg.execution.arms) == ("split", 3, 2)
    assert (
        resolve_args(_args("--config", str(f), "--parallel", "none")).execution.scheme == "serial"
    )
    back = tmp_path / "back.toml"
    back.write_text(to_toml(cfg))
    assert resolve(file=back) == cfg
    serial = PlanConfig.from_resolved(resolve())
    assert PlanConfig.from_resolved(cfg).hash() == serial.hash()
    assert PlanConfig.from_resolved(cfg).resolved().execution.scheme == "serial"
    with_file = PlanConfig(settings={**serial.settings, "execution": {"workers": 4}})
    assert with_file.hash() == serial.hash(), "a worker count re-planned a dataset"
    with pytest.raises(ConfigError, match="execution.scheme must be one of serial"):
        resolve(overrides={"execution": {"scheme": "ray"}})


def test_a_dataset_refuses_a_distributed_scheme_from_its_file(tmp_path, capsys):
    f = tmp_path / "e.toml"
    f.write_text('[execution]\nscheme = "batch"\n')
    assert main(["plan", "disc", "box", "--config", str(f), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "execution.scheme" in err and err.count("\n") == 1


def test_a_plan_stored_by_an_earlier_version_still_rebuilds(tmp_path):
    """Result files of earlier versions hold ``[policy] gamma = 0.98`` (for every
    policy) in their settings; ``mabgrasp simulate`` rebuilds their model from the
    model's sections alone (the plan's own sections are not read)."""
    import tomllib

    from mabgrasp.physics.plans import rebuild_problem

    settings = tomllib.loads(to_toml(resolve(overrides={"problem": {"n_grasps": 20}})))
    settings["policy"] = {"name": "thompson", "gamma": 0.98}  # the earlier form
    with pytest.raises(ConfigError, match="unknown key policy.gamma"):
        resolve(file=settings)  # a configuration file of that form is refused
    plan = {"shape": "disc", "sha256": "", "settings": settings,
            "result": {"best_arm": 3, "j1": None}}
    problem, cfg, changed = rebuild_problem(plan)
    assert problem.n_arms == 20 and not changed
