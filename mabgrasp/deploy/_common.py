"""Shared pieces of the offline deployment checks: YAML loading and messages."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mabgrasp.errors import ConfigError, one_line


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
        raise ConfigError(f"{p}: not valid YAML: {one_line(str(exc))}") from None
    if len(docs) != 1:
        raise ConfigError(f"{p}: expected one YAML document, found {len(docs)}")
    if not isinstance(docs[0], dict):
        raise ConfigError(f"{p}: top level must be a mapping, got {type(docs[0]).__name__}")
    return docs[0]
