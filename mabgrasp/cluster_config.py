"""Offline checks for the deployment files under ``cluster/`` and ``docker/``.

Pure functions, used by ``tests/cluster`` and meant for a CLI: none of them
starts Ray, talks to a cloud or a Kubernetes API server, or runs Docker.

* :func:`validate_launcher_config` runs a Ray cluster-launcher YAML through Ray's
  own ``prepare_config`` and ``validate_config`` (the steps ``ray up`` starts
  with, before it contacts the cloud provider).
* :func:`strict_schema` and :func:`validate_kuberay_manifest` check a KubeRay
  manifest against the CRD's openAPIV3Schema with unknown fields as errors.
  Kubernetes would silently prune them, so a typo such as ``replica`` for
  ``replicas`` would otherwise go unnoticed.
* :func:`dockerfile_versions` reads the Ray and Python versions of the base
  image from a Dockerfile; :func:`image_references` lists the container images a
  config names.

Every failure raises :class:`mabgrasp.errors.ConfigError` with a one-line message.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shlex
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from mabgrasp.errors import ConfigError, one_line

__all__ = [
    "dockerfile_versions",
    "image_references",
    "load_yaml_document",
    "strict_schema",
    "validate_kuberay_manifest",
    "validate_launcher_config",
]

# Schema keywords whose value is a mapping from names to sub-schemas.
_SCHEMA_MAP_KEYWORDS = ("properties", "patternProperties", "definitions", "$defs")
# Schema keywords whose value is a list of sub-schemas.
_SCHEMA_LIST_KEYWORDS = ("allOf", "anyOf", "oneOf", "prefixItems")
# Schema keywords whose value is one sub-schema (``items`` may also be a list).
_SCHEMA_ONE_KEYWORDS = (
    "additionalProperties",
    "items",
    "additionalItems",
    "not",
    "if",
    "then",
    "else",
    "contains",
    "propertyNames",
)
_PRESERVE_UNKNOWN = "x-kubernetes-preserve-unknown-fields"
# Keys that name a container image in launcher configs and Kubernetes pod specs.
_IMAGE_KEYS = ("image", "head_image", "worker_image")
_MAX_MESSAGE = 300


def _one_line(text: object) -> str:
    return one_line(text, _MAX_MESSAGE)


def _format_path(path: Iterable[Any]) -> str:
    """Render a JSON path such as ``['spec', 'workerGroupSpecs', 0]`` readably.

    Parameters
    ----------
    path : iterable
        Keys (str) and list indices (int), outermost first.

    Returns
    -------
    str
        For example ``spec.workerGroupSpecs[0].replicas``; keys that are not plain
        identifiers are quoted (``available_node_types["ray.head.default"]``).
        The empty path is ``<root>``.
    """
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        elif re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", str(part)):
            out += f".{part}" if out else str(part)
        else:
            out += f"[{json.dumps(str(part))}]"
    return out or "<root>"


def load_yaml_document(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a YAML file holding exactly one mapping.

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    ConfigError
        The file cannot be read, is not YAML, holds several documents, or its top
        level is not a mapping.
    """
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read file: {exc.strerror or exc}") from None
    try:
        docs = [d for d in yaml.safe_load_all(text) if d is not None]
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {_one_line(str(exc))}") from None
    if len(docs) != 1:
        raise ConfigError(f"{p}: expected one YAML document, found {len(docs)}")
    if not isinstance(docs[0], dict):
        raise ConfigError(f"{p}: top level must be a mapping, got {type(docs[0]).__name__}")
    return docs[0]


def validate_launcher_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Check a Ray cluster-launcher YAML the way ``ray up`` does, offline.

    Loads the file, then applies Ray's
    ``ray.autoscaler._private.util.prepare_config`` (merges the provider's
    ``defaults.yaml``, rewrites ``provider.type: local`` configs into a single node
    type, fills per-node-type worker limits) and
    ``ray.autoscaler._private.util.validate_config`` (JSON-schema check against
    ``ray/autoscaler/ray-schema.json`` plus Ray's consistency checks).

    Neither step contacts a cloud: ``prepare_config`` only reads the provider's
    ``defaults.yaml`` from the Ray wheel. What ``ray up`` does next (provider
    bootstrap, e.g. creating AWS IAM roles, security groups and key pairs, and
    detecting instance resources) needs the cloud and is not done here.

    Parameters
    ----------
    path : str or os.PathLike
        The cluster YAML, e.g. ``cluster/aws.yaml``.

    Returns
    -------
    dict
        The prepared config, as ``ray up`` would go on to use it.

    Raises
    ------
    ConfigError
        The file cannot be loaded, or Ray rejects it. The message names the
        file and, for schema errors, the offending key path.
    """
    import jsonschema
    from ray.autoscaler._private.util import prepare_config, validate_config

    p = Path(path)
    raw = load_yaml_document(p)
    if not isinstance(raw.get("provider"), dict) or "type" not in raw["provider"]:
        raise ConfigError(f"{p}: provider.type is required (e.g. aws, local)")
    try:
        prepared = prepare_config(raw)
    except ImportError:
        raise
    except Exception as exc:  # Ray signals bad configs with many exception types.
        # Local-provider errors come through cli_logger.abort as click exceptions,
        # wrong types as TypeError, unknown providers as NotImplementedError, ...
        detail = _one_line(getattr(exc, "message", None) or str(exc) or type(exc).__name__)
        raise ConfigError(f"{p}: Ray's prepare_config rejected the config: {detail}") from exc
    try:
        validate_config(prepared)
    except jsonschema.ValidationError as exc:
        where = _format_path(exc.absolute_path)
        raise ConfigError(f"{p}: Ray's schema rejects {where}: {_one_line(exc.message)}") from exc
    except (ValueError, RuntimeError) as exc:
        raise ConfigError(f"{p}: Ray's validate_config failed: {_one_line(str(exc))}") from exc
    return prepared


def strict_schema(schema: Mapping[str, Any]) -> dict[str, Any]:
    """Return a copy of an openAPIV3 schema that rejects unknown fields.

    Kubernetes prunes fields a CRD does not declare, so a plain schema check
    accepts typos. The copy has ``additionalProperties: false`` added to every
    (sub-)schema that lists ``properties`` and sets neither
    ``additionalProperties`` nor a true ``x-kubernetes-preserve-unknown-fields``.

    The walk follows schema keywords only (``properties``, ``items``,
    ``additionalProperties``, ``allOf`` / ``anyOf`` / ``oneOf``, ...), so a field
    that happens to be called ``properties`` or ``type`` is handled correctly.

    Parameters
    ----------
    schema : Mapping
        An openAPIV3Schema, e.g. a CRD version's ``schema.openAPIV3Schema``.

    Returns
    -------
    dict
        A deep copy; ``schema`` itself is left unchanged.
    """
    out = copy.deepcopy(dict(schema))
    _make_strict(out)
    return out


def _make_strict(node: Any) -> None:
    """Add ``additionalProperties: false`` in place throughout one schema node."""
    if not isinstance(node, dict):
        return
    if (
        isinstance(node.get("properties"), dict)
        and "additionalProperties" not in node
        and not node.get(_PRESERVE_UNKNOWN, False)
    ):
        node["additionalProperties"] = False
    for key in _SCHEMA_MAP_KEYWORDS:
        sub = node.get(key)
        if isinstance(sub, dict):
            for child in sub.values():
                _make_strict(child)
    for key in _SCHEMA_LIST_KEYWORDS:
        sub = node.get(key)
        if isinstance(sub, list):
            for child in sub:
                _make_strict(child)
    for key in _SCHEMA_ONE_KEYWORDS:
        sub = node.get(key)
        if isinstance(sub, list):  # draft-4 tuple form of ``items``
            for child in sub:
                _make_strict(child)
        else:
            _make_strict(sub)


def validate_kuberay_manifest(
    manifest: Mapping[str, Any],
    schema_path: str | os.PathLike[str],
    *,
    kind: str | None = None,
    strict: bool = True,
) -> None:
    """Validate a KubeRay ``ray.io/v1`` manifest against its CRD schema.

    The whole object (``apiVersion``, ``kind``, ``metadata``, ``spec``) is checked
    with :mod:`jsonschema` against the CRD's openAPIV3Schema, by default made
    strict with :func:`strict_schema` so that unknown (e.g. misspelt) fields are
    errors. CEL rules (``x-kubernetes-validations``) and ``format`` are not
    evaluated; the API server does that on ``kubectl apply``.

    Parameters
    ----------
    manifest : Mapping
        The parsed manifest, e.g. from :func:`load_yaml_document`.
    schema_path : str or os.PathLike
        JSON file holding the openAPIV3Schema, e.g.
        ``../shared/schemas/kuberay/raycluster.v1.schema.json``.
    kind : str, optional
        Expected ``kind`` (``"RayCluster"``, ``"RayJob"``); not checked if None.
    strict : bool
        Treat unknown fields as errors (default). False checks the schema as is.

    Raises
    ------
    ConfigError
        The schema cannot be read, or the manifest does not conform. The message
        is one line naming the first offending path, e.g.
        ``RayCluster mabgrasp: spec.headGroupSpec: Additional properties are not
        allowed ('rayStartParam' was unexpected) (1 error)``.
    """
    import jsonschema

    sp = Path(schema_path)
    try:
        schema = json.loads(sp.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{sp}: cannot read schema: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{sp}: schema is not valid JSON: {exc}") from None
    if not isinstance(schema, dict):
        raise ConfigError(f"{sp}: schema must be a JSON object")
    if not isinstance(manifest, Mapping):
        raise ConfigError(f"manifest must be a mapping, got {type(manifest).__name__}")

    metadata = manifest.get("metadata")
    name = metadata.get("name") if isinstance(metadata, Mapping) else None
    label = f"{manifest.get('kind', '<no kind>')} {name or '<no name>'}"
    if manifest.get("apiVersion") != "ray.io/v1":
        raise ConfigError(
            f"{label}: apiVersion must be 'ray.io/v1', got {manifest.get('apiVersion')!r}"
        )
    if kind is not None and manifest.get("kind") != kind:
        raise ConfigError(f"{label}: kind must be {kind!r}, got {manifest.get('kind')!r}")
    if not isinstance(metadata, Mapping) or not (
        metadata.get("name") or metadata.get("generateName")
    ):
        raise ConfigError(f"{label}: metadata.name (or metadata.generateName) is required")

    checked = strict_schema(schema) if strict else schema
    # OpenAPI v3.0 schemas are closest to JSON Schema draft 4.
    validator = jsonschema.Draft4Validator(checked)
    errors = sorted(
        validator.iter_errors(dict(manifest)),
        key=lambda e: (_format_path(e.absolute_path), e.message),
    )
    if errors:
        first = errors[0]
        raise ConfigError(
            f"{label}: {_format_path(first.absolute_path)}: {_one_line(first.message)}"
            f" ({len(errors)} error{'s' if len(errors) != 1 else ''})"
        )


def image_references(document: Any) -> list[str]:
    """List the container images a launcher config or manifest names.

    Collects string values of ``image``, ``head_image`` and ``worker_image`` keys
    anywhere in the document (the launcher's ``docker`` sections, per-node-type
    ``docker.worker_image``, and ``containers[].image`` in Kubernetes pod specs).

    Parameters
    ----------
    document : Any
        A parsed YAML document.

    Returns
    -------
    list of str
        Distinct image references, sorted.
    """
    found: set[str] = set()
    stack = [document]
    while stack:
        node = stack.pop()
        if isinstance(node, Mapping):
            for key, value in node.items():
                if key in _IMAGE_KEYS and isinstance(value, str):
                    found.add(value)
                else:
                    stack.append(value)
        elif isinstance(node, list):
            stack.extend(node)
    return sorted(found)


def _dockerfile_instructions(text: str) -> list[tuple[str, str]]:
    """Split a Dockerfile into ``(INSTRUCTION, arguments)`` pairs.

    Handles comments and backslash line continuations; heredocs are not needed
    for the instructions read here (ARG, FROM).
    """
    out: list[tuple[str, str]] = []
    pending = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith("#")):
            continue
        if pending and line.startswith("#"):
            continue  # comment lines inside a continuation are dropped
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        full = (pending + line).strip()
        pending = ""
        if full:
            word, _, rest = full.partition(" ")
            out.append((word.upper(), rest.strip()))
    if pending.strip():
        word, _, rest = pending.strip().partition(" ")
        out.append((word.upper(), rest.strip()))
    return out


def _expand_args(value: str, args: Mapping[str, str]) -> str:
    """Substitute ``$NAME``, ``${NAME}`` and ``${NAME:-default}`` from ``args``."""

    def repl(match: re.Match[str]) -> str:
        name = match.group("braced") or match.group("bare")
        default = match.group("default")
        if args.get(name):
            return args[name]
        if default is not None:
            return default
        raise ConfigError(f"Dockerfile: ${name} is used in FROM but has no ARG default")

    pattern = r"\$(?:\{(?P<braced>\w+)(?::-(?P<default>[^}]*))?\}|(?P<bare>\w+))"
    return re.sub(pattern, repl, value)


def dockerfile_versions(path: str | os.PathLike[str]) -> tuple[str, str]:
    """Read the Ray and Python versions of a Dockerfile's official Ray base image.

    The final stage's ``FROM`` (following stage aliases back to an image) must be
    ``rayproject/ray:<ray version>-py<major><minor>[-<platform>]``, optionally
    with a ``docker.io/`` prefix or an ``@sha256:`` digest. ``ARG`` defaults
    declared before the first ``FROM`` are substituted.

    Parameters
    ----------
    path : str or os.PathLike
        The Dockerfile.

    Returns
    -------
    tuple of str
        ``(ray_version, python_version)``, e.g. ``("2.61.0", "3.11")``.

    Raises
    ------
    ConfigError
        The file cannot be read, has no ``FROM``, uses an undefined ARG there, or
        the base is not a versioned ``rayproject/ray`` image with a Python tag.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read file: {exc.strerror or exc}") from None

    global_args: dict[str, str] = {}
    stages: dict[str, str] = {}
    base: str | None = None
    for instruction, rest in _dockerfile_instructions(text):
        if instruction == "ARG" and base is None:
            try:
                items = shlex.split(rest)
            except ValueError as exc:
                raise ConfigError(f"{p}: cannot parse ARG {rest!r}: {exc}") from None
            for item in items:
                name, sep, default = item.partition("=")
                global_args[name] = default if sep else ""
        elif instruction == "FROM":
            words = [w for w in rest.split() if not w.startswith("--")]
            if not words:
                raise ConfigError(f"{p}: FROM without an image")
            try:
                image = _expand_args(words[0], global_args)
            except ConfigError as exc:
                raise ConfigError(f"{p}: {exc}") from None
            image = stages.get(image.lower(), image)  # FROM <earlier stage alias>
            if len(words) >= 3 and words[1].lower() == "as":
                stages[words[2].lower()] = image
            base = image
    if base is None:
        raise ConfigError(f"{p}: no FROM instruction")

    match = re.fullmatch(
        r"(?:docker\.io/)?rayproject/ray:(?P<ray>\d+\.\d+\.\d+)"
        r"-py(?P<major>\d)(?P<minor>\d+)(?:-[\w.-]+)?(?:@sha256:[0-9a-f]{64})?",
        base,
    )
    if match is None:
        raise ConfigError(
            f"{p}: base image {base!r} is not rayproject/ray:<ray version>-py<XY>[-<platform>]"
        )
    return match["ray"], f"{match['major']}.{match['minor']}"
