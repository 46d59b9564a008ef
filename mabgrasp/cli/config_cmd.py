"""Command-line front end of :mod:`mabgrasp.config.resolve`: the configuration flags of
``mabgrasp plan`` and the ``mabgrasp config show`` command.

Every flag defaults to None, meaning "not given": only given flags override the
file and the protocol (precedence flags > ``--config`` file > ``--protocol`` >
defaults).
"""

from __future__ import annotations

import argparse

from mabgrasp.bandits.registry import POLICY_NAMES
from mabgrasp.cli.argtypes import open_unit, positive_int
from mabgrasp.errors import ConfigError

# The protocols and the configuration are imported when a command needs them:
# building the parser must not load the pipeline (scipy, the GPIS).

#: argparse attribute -> (section, key) of the model options (what the grasp
#: problem is): every command that builds a problem takes these.
MODEL_FLAGS = {
    "grasps": ("problem", "n_grasps"),
    "seed": ("problem", "seed"),
    "grid": ("problem", "grid_size"),
    "crn": ("sampling", "crn"),
    "sigma_psi": ("uncertainty", "sigma_psi"),
    "sigma_y": ("uncertainty", "sigma_y"),
    "sigma_phi": ("uncertainty", "sigma_phi"),
    "sigma_t": ("uncertainty", "sigma_t"),
    "sigma_mu": ("uncertainty", "sigma_mu"),
    "mu_mean": ("uncertainty", "mu_mean"),
    "friction": ("uncertainty", "friction"),
    "mu_low": ("uncertainty", "mu_low"),
    "mu_high": ("uncertainty", "mu_high"),
    "pose_cov": ("uncertainty", "pose_cov"),
    "mesh_scale": ("mesh", "scale"),
    "mesh_grid": ("mesh", "grid"),
    "gripper": ("mesh", "gripper"),
    "shape_noise": ("mesh", "shape_noise"),
    "sigma_r": ("mesh", "sigma_r"),
    "closure": ("mesh", "closure"),
}

#: Flags that mean the same quantity in the mesh model's own units (metres):
#: for a mesh input they set ``[mesh]`` instead of ``[uncertainty]``.
MESH_ALIASES = {
    ("uncertainty", "sigma_t"): ("mesh", "sigma_t"),
    ("uncertainty", "mu_mean"): ("mesh", "mu_mean"),
    ("uncertainty", "sigma_mu"): ("mesh", "mu_std"),
}

#: argparse attribute -> (section, key) of every configuration flag of ``plan``:
#: the model options, the policy and the stopping rule.
PLAN_FLAGS = {
    **MODEL_FLAGS,
    "policy": ("policy", "name"),
    "policy_params": ("policy", "params"),
    "max_pulls": ("stopping", "max_pulls"),
    "epsilon": ("stopping", "epsilon"),
    "rule": ("stopping", "rule"),
    "verify": ("stopping", "verify_pulls"),
    "init_pulls": ("experiment", "init_pulls"),
    "parallel": ("execution", "scheme"),
    "workers": ("execution", "workers"),
    "arms_per_round": ("execution", "arms_per_round"),
}


def protocol_name(text: str) -> str:
    """argparse type: a protocol name (unknown names are a one-line error)."""
    from mabgrasp.config.presets import get_protocol

    try:
        return get_protocol(text).name
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def policy_param(text: str) -> tuple:
    """argparse type: ``KEY=VALUE``, VALUE read as a TOML value (``0.99``, ``true``,
    ``"line"``, ``[1, 2]``); a VALUE that is no TOML value is the string itself."""
    import tomllib

    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key.isidentifier():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return key, value.strip()


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def pose_covariance(text: str) -> tuple:
    """argparse type: ``"a,b,c"`` (a diagonal) or 9 numbers (row-major 3 x 3)
    over ``(tx, ty, phi)``, in cells^2 and rad^2."""
    vals = [_number(t) for t in text.replace(";", ",").split(",") if t.strip()]
    if len(vals) == 3:
        return tuple(tuple(vals[i] if i == j else 0.0 for j in range(3)) for i in range(3))
    if len(vals) == 9:
        return tuple(tuple(vals[3 * i : 3 * i + 3]) for i in range(3))
    raise argparse.ArgumentTypeError(
        f"expected 3 (diagonal) or 9 (row-major 3x3) numbers, got {len(vals)}"
    )


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """The model options: ``--protocol``, ``--config`` and the flags of the problem,
    the sampling and the uncertainty (:data:`MODEL_FLAGS`). ``plan``, ``evaluate``,
    ``blur`` and ``config show`` take them from here, so they mean the same in each."""
    g = p.add_argument_group("model (flags > --config file > --protocol > defaults)")
    g.add_argument(
        "--protocol",
        type=protocol_name,
        default=None,
        help="stated or original (default: the file's, else stated)",
    )
    g.add_argument(
        "--config",
        metavar="FILE",
        default=None,
        help="TOML file of settings (see `mabgrasp config show`)",
    )
    g.add_argument("--grasps", type=positive_int, default=None, help="candidate grasps K (1000)")
    g.add_argument("--seed", type=_int, default=None, help="seed (0)")
    g.add_argument("--grid", type=_int, default=None, help="workspace size M (40)")
    g.add_argument(
        "--independent",
        dest="crn",
        action="store_const",
        const=False,
        default=None,
        help="independent shape samples per pull instead of common random numbers",
    )
    for name, what in (
        ("sigma-psi", "std of the axis angle (rad)"),
        ("sigma-y", "std of each grasp-centre coordinate (cells)"),
        ("sigma-phi", "std of the object rotation (rad)"),
        ("sigma-t", "std of each object-translation coordinate (cells)"),
        ("sigma-mu", "std of the friction coefficient (normal law)"),
        ("mu-mean", "mean friction coefficient (normal law)"),
        ("mu-low", "lower friction bound (uniform law)"),
        ("mu-high", "upper friction bound (uniform law)"),
    ):
        g.add_argument(f"--{name}", type=_number, default=None, help=what)
    g.add_argument(
        "--friction",
        choices=("normal", "uniform"),
        default=None,
        help="friction law: truncated normal or uniform on [mu-low, mu-high]",
    )
    g.add_argument(
        "--pose-cov",
        type=pose_covariance,
        default=None,
        metavar="A,B,C|9 NUMBERS",
        help="pose covariance over (tx, ty, phi), cells^2 and rad^2: a diagonal or "
        "a row-major 3x3; replaces sigma-t and sigma-phi",
    )
    m = p.add_argument_group(
        "3D meshes (for a mesh input --sigma-t is metres, and --mu-mean "
        "and --sigma-mu set the mesh's friction)"
    )
    m.add_argument(
        "--mesh-scale",
        type=_number,
        default=None,
        help="factor applied to the mesh's coordinates (0.001 for millimetres; 1)",
    )
    m.add_argument(
        "--mesh-grid", type=_int, default=None, help="SDF nodes along the mesh's longest side (100)"
    )
    m.add_argument(
        "--gripper",
        default=None,
        metavar="NAME|FILE",
        help="gripper preset (robotiq-2f85, franka, yumi) or a TOML/JSON file",
    )
    m.add_argument(
        "--shape-noise",
        type=_number,
        default=None,
        help="SDF std where the camera saw nothing (m; 0: the exact mesh; 0.002)",
    )
    m.add_argument(
        "--sigma-r",
        type=_number,
        default=None,
        help="std of the object rotation, per axis (rad; 0.1)",
    )
    m.add_argument(
        "--closure",
        choices=("lp", "nguyen"),
        default=None,
        help="force closure: exact LP on the soft-finger wrenches, or Nguyen's test",
    )


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    """The model options (:func:`add_model_arguments`) and those of the plan itself:
    the policy and the stopping rule (:data:`PLAN_FLAGS`)."""
    add_model_arguments(p)
    g = p.add_argument_group("plan (flags > --config file > --protocol > defaults)")
    g.add_argument("--policy", choices=POLICY_NAMES, default=None, help="default thompson")
    g.add_argument("--max-pulls", type=positive_int, default=None, help="pull budget T_s (10000)")
    g.add_argument(
        "--epsilon",
        type=open_unit,
        default=None,
        help="also stop when the stopping rule at this width fires",
    )
    g.add_argument(
        "--rule",
        choices=("interval", "separation"),
        default=None,
        help="stopping rule used with --epsilon (Eq. 5 interval width, or separation)",
    )
    g.add_argument(
        "--verify",
        metavar="N",
        type=_int,
        default=None,
        help="N fresh samples of the returned grasp give its calibrated (Clopper-"
        "Pearson) 95%% interval; not counted in --max-pulls (default 0: off)",
    )
    g.add_argument(
        "--policy-param",
        dest="policy_params",
        metavar="KEY=VALUE",
        type=policy_param,
        action="append",
        default=None,
        help="a parameter of the policy's constructor, VALUE read as TOML; "
        "repeatable; `mabgrasp config show --policy NAME` lists a "
        "policy's parameters",
    )
    g.add_argument(
        "--init-pulls",
        type=_int,
        default=None,
        help="pull every arm this many times first (stated 0, original 1)",
    )
    add_execution_arguments(p)


def _scheme(text: str) -> str:
    """argparse type of ``--parallel``: a Ray scheme, or ``none`` (``serial``)."""
    names = {"none": "serial", "serial": "serial", "batch": "batch", "split": "split"}
    if text not in names:
        raise argparse.ArgumentTypeError(
            f"invalid choice: {text!r} (choose from none, batch, split)"
        )
    return names[text]


def add_execution_arguments(p: argparse.ArgumentParser) -> None:
    """Where one object's plan runs (``[execution]``)."""
    g = p.add_argument_group("execution (flags > --config file > defaults)")
    g.add_argument(
        "--parallel",
        type=_scheme,
        default=None,
        metavar="{none,batch,split}",
        help="run on Ray: split the arms across actors, or M arms per round "
        "(default none: this process)",
    )
    g.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="Ray sample workers of --parallel (default 2); with many objects, "
        "objects planned at once (default: the cluster's CPUs)",
    )
    g.add_argument(
        "--arms-per-round",
        type=positive_int,
        default=None,
        help="arms per round M (batch, default 8) or arm subsets M (split, default 2)",
    )


def resolve_args(args, default_protocol: str = "stated"):
    """The :class:`~mabgrasp.config.resolve.ResolvedConfig` ``args`` ask for (see
    :func:`mabgrasp.config.resolve.resolve`)."""
    from mabgrasp.config.resolve import flag_overrides, resolve

    overrides = flag_overrides(args, PLAN_FLAGS)
    if _is_mesh(getattr(args, "shape", None)):
        for (sec, key), (to_sec, to_key) in MESH_ALIASES.items():
            if key in overrides.get(sec, {}):
                overrides.setdefault(to_sec, {})[to_key] = overrides[sec].pop(key)
    return resolve(
        getattr(args, "protocol", None),
        getattr(args, "config", None),
        overrides,
        default_protocol=default_protocol,
    )


def _is_mesh(spec) -> bool:
    from mabgrasp.models.registry import model_kind

    return spec is not None and model_kind(spec) == "mesh"


def cmd_config_show(args) -> int:
    from mabgrasp.config.resolve import to_toml

    print(to_toml(resolve_args(args)), end="")
    return 0


def register(sub) -> None:
    """The ``config`` command (``config show``)."""
    p = sub.add_parser("config", help="show the resolved configuration as TOML")
    csub = p.add_subparsers(dest="config_command", required=True, parser_class=type(p))
    s = csub.add_parser("show", help="print the resolved configuration (readable by --config)")
    add_config_arguments(s)
    s.set_defaults(func=cmd_config_show)
