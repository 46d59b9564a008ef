"""The whole configuration of a plan: protocol, TOML file and overrides, resolved.

Precedence, lowest first: the dataclass defaults, the protocol
(:mod:`mabgrasp.config.presets`), the file (``--config FILE``), then explicit
overrides (command-line flags). A file is TOML (read with :mod:`tomllib`) with
an optional top-level ``protocol = "original"`` and one table per section:

``[problem]``      :class:`~mabgrasp.config.presets.ProblemSettings`
``[shape]``        :class:`~mabgrasp.planar.standardise.ShapeConfig`
``[observation]``  :class:`~mabgrasp.planar.observation.ObservationConfig`
``[gpis]``         :class:`~mabgrasp.planar.gpis.GPISConfig`
``[candidates]``   :class:`~mabgrasp.planar.grasps.CandidateConfig`
``[uncertainty]``  :class:`~mabgrasp.planar.uncertainty.Uncertainty`
``[sampling]``     :class:`~mabgrasp.config.presets.SamplingSettings`
``[truth]``        :class:`~mabgrasp.config.presets.TruthSettings`
``[experiment]``   :class:`~mabgrasp.config.presets.ExperimentSettings`
``[mesh]``         :class:`~mabgrasp.mesh.config.MeshConfig` (3D inputs; its
                   ``n_grasps`` and ``seed`` are ``[problem]``'s)
``[policy]``       :class:`PolicySettings`: ``name``, and the policy's own
                   parameters in ``[policy.params]``
``[stopping]``     :class:`StoppingSettings`
``[execution]``    :class:`ExecutionSettings`: where one object's plan runs (this
                   process, or a Ray scheme)

Keys are the dataclass field names. Arrays are tuples; an empty array is
``None`` for fields whose default is ``None`` (TOML has no null). Unknown
sections or keys, wrong types and out-of-range values raise
:class:`~mabgrasp.errors.ConfigError` naming ``section.key``.
:func:`to_toml` writes a resolved configuration that :func:`resolve` reads
back unchanged.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from mabgrasp.config.plan import (
    POLICIES,
    RULES,
    SCHEMES,
    ExecutionSettings,
    PolicySettings,
    StoppingSettings,
)
from mabgrasp.config.presets import PROTOCOL_NAMES, Protocol, get_protocol
from mabgrasp.errors import ConfigError
from mabgrasp.mesh.config import MeshConfig

__all__ = [
    "POLICIES",
    "RULES",
    "SCHEMES",
    "SECTIONS",
    "ExecutionSettings",
    "PolicySettings",
    "ResolvedConfig",
    "StoppingSettings",
    "flag_overrides",
    "load_file",
    "model_settings",
    "resolve",
    "to_toml",
    "toml_value",
]


@dataclass(frozen=True)
class ResolvedConfig:
    """The one specification of a plan: the model (a protocol with its overrides,
    and ``[mesh]``), the policy with its own parameters, the stopping rule and
    the execution scheme. Every front end builds its plan from one
    (:mod:`mabgrasp.config.build`)."""

    protocol: Protocol
    policy: PolicySettings = field(default_factory=PolicySettings)
    stopping: StoppingSettings = field(default_factory=StoppingSettings)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    execution: ExecutionSettings = field(default_factory=ExecutionSettings)

    def mesh_model(self) -> MeshConfig:
        """The mesh model's settings: ``[mesh]`` with ``[problem]``'s ``n_grasps``
        and ``seed`` (one meaning each, whatever the input)."""
        p = self.protocol.problem
        return dataclasses.replace(self.mesh, n_grasps=p.n_grasps, seed=p.seed)

    def section(self, name: str):
        """The settings object of section ``name``."""
        if name in _PLAN_SECTIONS:
            return getattr(self, name)
        return getattr(self.protocol, name)


_PROTOCOL_SECTIONS = (
    "problem",
    "shape",
    "observation",
    "gpis",
    "candidates",
    "uncertainty",
    "sampling",
    "truth",
    "experiment",
)
_PLAN_SECTIONS = ("mesh", "policy", "stopping", "execution")

#: Fields of a section that another section sets: section -> {key: where}.
_SET_ELSEWHERE = {"mesh": {"n_grasps": "problem.n_grasps", "seed": "problem.seed"}}

#: Sections of a configuration file, in the order :func:`to_toml` writes them.
SECTIONS = _PROTOCOL_SECTIONS + _PLAN_SECTIONS


def _from_toml(value, default):
    """A TOML value as the field wants it: arrays as tuples, ``[]`` as None
    where the default is None."""
    if isinstance(value, list):
        if not value and default is None:
            return None
        return tuple(_from_toml(v, 0) for v in value)
    return value


def _apply_policy(obj: PolicySettings, values: dict, where: str) -> PolicySettings:
    """``[policy]`` over ``obj``: a new ``name`` starts from no parameters (they
    belong to the policy named below them); ``params`` are merged by key."""
    values = dict(values)
    name = values.pop("name", obj.name)
    given = values.pop("params", None)
    if values:
        raise ConfigError(
            f"{where}unknown key policy.{next(iter(values))}; valid keys: name, params"
        )
    if given is not None and not isinstance(given, Mapping | list | tuple):
        raise ConfigError(f"{where}policy.params must be a table of keys, got {given!r}")
    params = dict(obj.params) if name == obj.name else {}
    params.update(dict(given or {}))
    try:
        return PolicySettings(name=name, params=params)
    except ConfigError as exc:
        raise ConfigError(f"{where}policy.{exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}policy: {exc}") from None


def _apply(obj, section: str, values: dict, where: str):
    if not isinstance(values, dict):
        raise ConfigError(f"{where}{section} must be a table of keys, got {values!r}")
    if section == "policy":
        return _apply_policy(obj, values, where)
    fields = {f.name: f for f in dataclasses.fields(obj)}
    elsewhere = _SET_ELSEWHERE.get(section, {})
    changes = {}
    for key, value in values.items():
        if key in elsewhere:
            raise ConfigError(f"{where}{section}.{key} is set by {elsewhere[key]}")
        if key not in fields:
            raise ConfigError(
                f"{where}unknown key {section}.{key}; valid keys: {', '.join(fields)}"
            )
        changes[key] = _from_toml(value, getattr(obj, key))
    if not changes:
        return obj
    try:
        return dataclasses.replace(obj, **changes)
    except ConfigError as exc:
        raise ConfigError(f"{where}{section}.{exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}{section}: {exc}") from None


def model_settings(settings: dict) -> dict:
    """Parsed settings without the plan's own sections (``[policy]``, ``[stopping]``,
    ``[execution]``): what rebuilds a stored plan's model, whichever version of
    those sections the plan was written with (``[policy] gamma`` before the
    policy's parameters moved to ``[policy.params]``)."""
    return {k: v for k, v in settings.items() if k not in ("policy", "stopping", "execution")}


def load_file(path: str | Path) -> dict:
    """Parse a TOML configuration file (not yet validated against the sections).

    Raises
    ------
    ConfigError
        Missing file or invalid TOML (the message names the file).
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: {exc}") from None


def resolve(
    protocol: str | None = None,
    file: str | Path | dict | None = None,
    overrides: dict | None = None,
    *,
    default_protocol: str = "stated",
) -> ResolvedConfig:
    """The configuration after every layer.

    Parameters
    ----------
    protocol : str, optional
        Protocol name given explicitly (a flag); wins over the file's
        ``protocol`` key, which wins over ``default_protocol``.
    file : path or dict, optional
        A TOML file, or its already parsed contents.
    overrides : dict, optional
        ``{section: {key: value}}`` applied last (command-line flags).
    default_protocol : str
        The protocol when neither a flag nor the file names one.

    Returns
    -------
    ResolvedConfig
    """
    data = {} if file is None else (file if isinstance(file, dict) else load_file(file))
    where = "" if file is None or isinstance(file, dict) else f"{file}: "
    data = dict(data)
    name = data.pop("protocol", None)
    if name is not None and not isinstance(name, str):
        raise ConfigError(f"{where}protocol must be a string, got {name!r}")
    for key in data:
        if key not in SECTIONS:
            raise ConfigError(
                f"{where}unknown section {key!r}; valid sections: protocol, {', '.join(SECTIONS)}"
            )
    if name is not None:
        # Checked even when a flag overrides it: the file is wrong either way.
        try:
            get_protocol(name)
        except ConfigError as exc:
            raise ConfigError(f"{where}protocol: {exc}") from None
    proto = get_protocol(protocol or name or default_protocol)
    cfg = ResolvedConfig(protocol=proto)
    for layer, prefix in ((data, where), (overrides or {}, "")):
        for key in layer:
            if key not in SECTIONS:
                raise ConfigError(f"unknown section {key!r}")
        cfg = _merge(cfg, layer, prefix)
    return cfg


def _merge(cfg: ResolvedConfig, layer: dict, where: str) -> ResolvedConfig:
    proto_changes = {}
    plan_changes = {}
    for section in SECTIONS:
        if section not in layer or not layer[section]:
            continue
        new = _apply(cfg.section(section), section, layer[section], where)
        (plan_changes if section in _PLAN_SECTIONS else proto_changes)[section] = new
    if proto_changes:
        cfg = dataclasses.replace(cfg, protocol=cfg.protocol.replace(**proto_changes))
    if plan_changes:
        cfg = dataclasses.replace(cfg, **plan_changes)
    return cfg


def toml_value(v) -> str:
    """``v`` as a TOML value (a tuple as an array; None as ``[]``)."""
    return _toml_value(v)


def _toml_value(v) -> str:
    if v is None:
        return "[]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ConfigError(f"cannot write {v!r} as TOML")


def to_toml(cfg: ResolvedConfig) -> str:
    """``cfg`` as TOML that :func:`resolve` (with no protocol flag) reads back
    unchanged."""
    proto = cfg.protocol
    lines = [f"# mabgrasp configuration; protocols: {', '.join(PROTOCOL_NAMES)}"]
    if proto.description:
        lines.append(f"# {proto.name}: {proto.description}")
    lines.append(f"protocol = {_toml_value(proto.name)}")
    for section in SECTIONS:
        obj = cfg.section(section)
        lines += ["", f"[{section}]"]
        if section == "policy":
            lines += _policy_toml(cfg.policy)
            continue
        for f in dataclasses.fields(obj):
            if f.name not in _SET_ELSEWHERE.get(section, {}):
                lines.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}")
    return "\n".join(lines) + "\n"


def _shown_default(value) -> str:
    """A parameter's default in a comment: TOML where it has a TOML form."""
    return _toml_value(value) if isinstance(value, bool | int | float | str) else repr(value)


def _policy_toml(policy: PolicySettings) -> list[str]:
    """``[policy]`` and its ``[policy.params]`` (the parameters given), with a
    comment naming every parameter the policy takes."""
    from mabgrasp.bandits.registry import policy_class, policy_signature

    sig = policy_signature(policy.name)
    given = dict(policy_class(policy.name).config_defaults)
    shown = ", ".join(
        f"{k} = {given[k]}"
        if k in given
        else k
        if p.default is p.empty
        else f"{k} = {_shown_default(p.default)}"
        for k, p in sig.items()
    )
    lines = [
        f"name = {_toml_value(policy.name)}",
        "",
        f"# {policy.name} takes: {shown or 'no parameters'}",
        "[policy.params]",
    ]
    return lines + [f"{k} = {_toml_value(v)}" for k, v in policy.params]


def flag_overrides(args, table: dict) -> dict:
    """``{section: {key: value}}`` from the argparse attributes in ``table``
    (``attr -> (section, key)``) that were given (not None)."""
    out: dict = {}
    for attr, (section, key) in table.items():
        v = getattr(args, attr, None)
        if v is not None:
            out.setdefault(section, {})[key] = v
    return out
