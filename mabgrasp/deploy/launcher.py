"""Ray cluster-launcher configs, checked offline the way ``ray up`` starts.

Ray has no public API for this: :func:`ray_launcher_checks` is the one place
that imports Ray's private ``ray.autoscaler._private.util``, and the tests pin
it to the Ray version in ``pyproject.toml``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from mabgrasp.deploy._common import _format_path, load_yaml_document
from mabgrasp.errors import ConfigError, one_line

#: The Ray release whose private launcher functions this module was written against.
PINNED_RAY = "2.61.0"


def ray_launcher_checks():
    """Ray's ``prepare_config`` and ``validate_config`` (private API).

    Returns
    -------
    prepare_config, validate_config : callables

    Raises
    ------
    ConfigError
        This Ray no longer has them where 2.61 keeps them.
    """
    try:
        from ray.autoscaler._private.util import prepare_config, validate_config
    except ImportError as exc:
        import ray

        raise ConfigError(f"Ray {ray.__version__} has no ray.autoscaler._private.util."
                          f"prepare_config/validate_config (written against Ray {PINNED_RAY}): "
                          f"{one_line(exc)}") from None
    return prepare_config, validate_config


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

    prepare_config, validate_config = ray_launcher_checks()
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
        detail = one_line(getattr(exc, "message", None) or str(exc) or type(exc).__name__)
        raise ConfigError(f"{p}: Ray's prepare_config rejected the config: {detail}") from exc
    try:
        validate_config(prepared)
    except jsonschema.ValidationError as exc:
        where = _format_path(exc.absolute_path)
        raise ConfigError(f"{p}: Ray's schema rejects {where}: {one_line(exc.message)}") from exc
    except (ValueError, RuntimeError) as exc:
        raise ConfigError(f"{p}: Ray's validate_config failed: {one_line(str(exc))}") from exc
    return prepared
