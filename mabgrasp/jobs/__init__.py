"""Plans as Ray jobs, and a local Ray cluster to run them on.

* :mod:`mabgrasp.jobs.cluster`: :func:`start_cluster`, :func:`cluster_status` and
  :func:`stop_cluster` for a single-node cluster on 127.0.0.1 with its own ports,
  temp dir and authentication token, recorded in a state file.
* :mod:`mabgrasp.jobs.client`: :class:`Client` submits ``mabgrasp plan`` as Ray
  jobs (shipping shape files with them) and reads back
  :class:`~mabgrasp.planning.planner.PlanResult` objects.
* :mod:`mabgrasp.jobs.commands`: the ``mabgrasp cluster|submit|jobs|status|logs|cancel|
  result`` commands.

Names are imported on first use: ``mabgrasp``'s command line imports this package
for every command, and the client brings in Ray's job SDK.
"""

from __future__ import annotations

from types import MappingProxyType

_EXPORTS = MappingProxyType({
    "Client": "mabgrasp.jobs.client",
    "Job": "mabgrasp.jobs.client",
    "JobRecord": "mabgrasp.jobs.client",
    "PlanRequest": "mabgrasp.jobs.client",
    "parse_plan_argv": "mabgrasp.jobs.client",
    "ClusterConfig": "mabgrasp.jobs.cluster",
    "ClusterInfo": "mabgrasp.jobs.cluster",
    "ClusterStatus": "mabgrasp.jobs.cluster",
    "StopReport": "mabgrasp.jobs.cluster",
    "cluster_status": "mabgrasp.jobs.cluster",
    "default_state_file": "mabgrasp.jobs.cluster",
    "load_cluster": "mabgrasp.jobs.cluster",
    "start_cluster": "mabgrasp.jobs.cluster",
    "stop_cluster": "mabgrasp.jobs.cluster",
})

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'mabgrasp.jobs' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
