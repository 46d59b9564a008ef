"""Actor lifecycle: starting and reusing worker actors and their placement
groups (:class:`WarmActors`)."""

from __future__ import annotations

import ray
from ray.util.placement_group import PlacementGroup

from mabgrasp.distributed.placement import DEFAULT_STRATEGY, check_strategy, release
from mabgrasp.distributed.ray_helpers import kill_actors
from mabgrasp.distributed.workers import start_workers
from mabgrasp.errors import ConfigError

__all__ = ["WarmActors", "acquire_workers", "check_warm"]

#: How long a busy cluster may take to free a worker group, unless told.
SETUP_TIMEOUT_S = 120.0


def acquire_workers(pool: WarmActors, n: int, options: dict | None,
                    timeout_s: float = SETUP_TIMEOUT_S) -> tuple[list, int]:
    """``n`` worker actors of ``pool`` (warm ones, else new) and the source version to load."""
    return pool.workers_for(n, options, timeout_s), pool.next_version()


class WarmActors:
    """Worker actors kept alive between plans, so consecutive plans skip their start-up.

    Creating an actor costs seconds (a new process importing mabgrasp and
    numba). Pass one ``WarmActors`` to several :func:`plan_distributed` calls
    inside one Ray session; each plan re-sends its source and configuration
    (tagged with a new version), exactly as after a restart. The same workers
    serve both schemes (sample workers in ``batch``, subset hosts in
    ``split``), one CPU each. ``actor_options`` apply when a worker is first
    created. A plan without warm actors runs on a ``WarmActors`` of its own,
    closed when it ends.

    The workers' CPUs are reserved in placement groups (one bundle per
    worker, :mod:`~mabgrasp.distributed.placement`): one group for each set of
    workers started together, kept as long as those workers and removed by
    :meth:`close`.

    Parameters
    ----------
    strategy : str
        Placement strategy of the groups (default ``PACK``: see
        :mod:`~mabgrasp.distributed.placement`).

    Example::

        with ray_session(), WarmActors() as warm:
            for shape in shapes:
                plan_distributed(shape, scheme="split", actors=warm)
    """

    def __init__(self, strategy: str = DEFAULT_STRATEGY) -> None:
        self.strategy = check_strategy(strategy)
        self.workers: list = []
        self.groups: list[PlacementGroup] = []
        self._version = 0

    def next_version(self) -> int:
        self._version += 1
        return self._version

    def workers_for(self, n: int, options: dict | None = None,
                    timeout_s: float = SETUP_TIMEOUT_S) -> list:
        """The first ``n`` workers, starting the missing ones with ``options`` in a
        new placement group (reserved within ``timeout_s``).

        Raises
        ------
        PlacementError
            The cluster cannot hold the missing workers' group.
        """
        if len(self.workers) < n:
            workers, group = start_workers(n - len(self.workers), first_id=len(self.workers),
                                           options=options, timeout_s=timeout_s,
                                           strategy=self.strategy)
            self.groups.append(group)
            self.workers += workers
        return self.workers[:n]

    def close(self) -> None:
        """Kill all the actors and remove their placement groups."""
        kill_actors(self.workers)
        for group in self.groups:
            release(group)
        self.workers = []
        self.groups = []

    def __enter__(self) -> WarmActors:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_warm(actors: WarmActors | None) -> None:
    if actors is not None and not ray.is_initialized():
        # A plan that starts Ray also stops it, and the warm actors with it.
        raise ConfigError("warm actors need a Ray connection that outlives the plan: "
                          "use them inside ray_session() (or after ray.init())")
