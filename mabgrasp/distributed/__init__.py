"""Distributed planning on Ray: worker actors (one CPU each), a coordinator in
the driver, and two parallel schemes (``split`` arm subsets and ``batch`` rounds).

Importing this package imports Ray; the serial planner does not need it.
"""

from mabgrasp.distributed.coordinator import Coordinator
from mabgrasp.distributed.facade import (
    DistributedBruteForce,
    DistributedConfig,
    DistributedPlan,
    WarmActors,
    brute_force_distributed,
    plan_distributed,
    resolve_source,
)
from mabgrasp.distributed.sample_pool import SamplePool
from mabgrasp.distributed.session import RaySession, connect, probe_address, ray_session
from mabgrasp.distributed.subset import StaleStateError, SubsetActor
from mabgrasp.distributed.workers import (
    SampleWorker,
    SampleWorkerActor,
    StaleSourceError,
    start_workers,
)

__all__ = [
    "Coordinator", "StaleStateError", "SubsetActor",
    "DistributedBruteForce", "DistributedConfig", "DistributedPlan", "brute_force_distributed",
    "plan_distributed", "resolve_source", "RaySession", "connect", "probe_address",
    "ray_session", "SamplePool", "SampleWorker", "SampleWorkerActor", "StaleSourceError",
    "start_workers", "WarmActors",
]
