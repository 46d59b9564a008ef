"""KubeRay manifests against the CRD's openAPIV3Schema, unknown fields as errors.

Kubernetes silently prunes unknown fields, so a typo such as ``replica`` for
``replicas`` would otherwise go unnoticed.
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mabgrasp.deploy._common import _format_path
from mabgrasp.errors import ConfigError, one_line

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
            f"{label}: {_format_path(first.absolute_path)}: {one_line(first.message)}"
            f" ({len(errors)} error{'s' if len(errors) != 1 else ''})"
        )
