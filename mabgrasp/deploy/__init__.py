"""Offline checks for the deployment files under ``cluster/`` and ``docker/``.

Pure functions, used by ``tests/cluster`` and meant for a CLI; outside the
pipeline packages (they need jsonschema, a test extra, and Ray's launcher): none of them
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

from mabgrasp.deploy._common import load_yaml_document
from mabgrasp.deploy.images import dockerfile_versions, image_references
from mabgrasp.deploy.kuberay import strict_schema, validate_kuberay_manifest
from mabgrasp.deploy.launcher import validate_launcher_config

__all__ = [
    "dockerfile_versions",
    "image_references",
    "load_yaml_document",
    "strict_schema",
    "validate_kuberay_manifest",
    "validate_launcher_config",
]
