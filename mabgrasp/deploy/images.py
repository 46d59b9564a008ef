"""Container images: the ones a config names, and a Dockerfile's base versions."""

from __future__ import annotations

import os
import re
import shlex
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mabgrasp.errors import ConfigError

# Keys that name a container image in launcher configs and Kubernetes pod specs.
_IMAGE_KEYS = ("image", "head_image", "worker_image")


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
