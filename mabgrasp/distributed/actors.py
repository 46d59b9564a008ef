"""Actor lifecycle: starting, reusing (:class:`WarmActors`), checking and killing."""

from __future__ import annotations

import ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

from mabgrasp.distributed.coordinator import CoordinatorActor
from mabgrasp.distributed.subset import SubsetActorActor
from mabgrasp.distributed.workers import (
    start_workers,
)
from mabgrasp.errors import ClusterError, ConfigError
from mabgrasp.planning.planner import build_stopping


def kill_actors(actors) -> None:
    for actor in actors:
        if actor is None:
            continue
        try:
            ray.kill(actor, no_restart=True)
        except Exception:  # already gone, or Ray is shutting down
            pass


def acquire_workers(warm: WarmActors | None, n: int, options: dict | None) -> tuple[list, int]:
    """``n`` sample workers (warm ones, else new) and the source version to load."""
    if warm is not None:
        return warm.workers_for(n, options), warm.next_version()
    return start_workers(n, options=options), 0


def new_coordinator(options: dict | None, *args):
    here = ray.get_runtime_context().get_node_id()
    # On the driver's node (hard: a soft preference was seen landing elsewhere):
    # it holds the authoritative posterior, which should not depend on any
    # other node staying up.
    pin = NodeAffinitySchedulingStrategy(here, soft=False)
    opts = {"scheduling_strategy": pin, "max_restarts": 0}
    opts.update(options or {})
    return CoordinatorActor.options(**opts).remote(*args)


def new_subsets(m: int, options: dict | None) -> list:
    opts = {"max_restarts": -1, "max_task_retries": 0, "scheduling_strategy": "SPREAD"}
    opts.update(options or {})
    return [SubsetActorActor.options(**opts).remote() for _ in range(m)]


class WarmActors:
    """Actors kept alive between plans, so consecutive plans skip their start-up.

    Creating an actor costs seconds (a new process importing mabgrasp and
    numba). Pass one ``WarmActors`` to several :func:`plan_distributed` calls
    inside one Ray session; each plan re-sends its source and configuration
    (tagged with a new version), exactly as after a restart. ``actor_options``
    apply when an actor is first created.

    Example::

        with ray_session(), WarmActors() as warm:
            for shape in shapes:
                plan_distributed(shape, scheme="split", actors=warm)
    """

    def __init__(self) -> None:
        self.workers: list = []
        self.subsets: list = []
        self.coordinator = None
        self._version = 0

    def next_version(self) -> int:
        self._version += 1
        return self._version

    def workers_for(self, n: int, options: dict | None = None) -> list:
        if len(self.workers) < n:
            self.workers += start_workers(n - len(self.workers), first_id=len(self.workers),
                                          options=options)
        return self.workers[:n]

    def subsets_for(self, m: int, options: dict | None = None) -> list:
        if len(self.subsets) < m:
            self.subsets += new_subsets(m - len(self.subsets), options)
        return self.subsets[:m]

    def coordinator_for(self, options: dict | None = None):
        if self.coordinator is None:
            self.coordinator = new_coordinator(options, 1, build_stopping(1), 0)
        return self.coordinator

    def close(self) -> None:
        """Kill all the actors."""
        kill_actors([*self.subsets, *self.workers, self.coordinator])
        self.workers, self.subsets, self.coordinator = [], [], None

    def __enter__(self) -> WarmActors:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_warm(actors: WarmActors | None) -> None:
    if actors is not None and not ray.is_initialized():
        # A plan that starts Ray also stops it, and the warm actors with it.
        raise ConfigError("warm actors need a Ray connection that outlives the plan: "
                          "use them inside ray_session() (or after ray.init())")


def check_capacity(workers: int) -> None:
    cpus = float(ray.cluster_resources().get("CPU", 0.0))
    if cpus < workers:
        raise ClusterError(f"the Ray cluster has {cpus:g} CPUs; {workers} sample workers "
                           f"need {workers} (one each)")
