"""Actor lifecycle: starting and reusing worker actors (:class:`WarmActors`)."""

from __future__ import annotations

import ray

from mabgrasp.distributed.ray_helpers import kill_actors
from mabgrasp.distributed.workers import start_workers
from mabgrasp.errors import ConfigError

__all__ = ["WarmActors", "acquire_workers", "check_warm"]


def acquire_workers(warm: WarmActors | None, n: int, options: dict | None) -> tuple[list, int]:
    """``n`` worker actors (warm ones, else new) and the source version to load."""
    if warm is not None:
        return warm.workers_for(n, options), warm.next_version()
    return start_workers(n, options=options), 0


class WarmActors:
    """Worker actors kept alive between plans, so consecutive plans skip their start-up.

    Creating an actor costs seconds (a new process importing mabgrasp and
    numba). Pass one ``WarmActors`` to several :func:`plan_distributed` calls
    inside one Ray session; each plan re-sends its source and configuration
    (tagged with a new version), exactly as after a restart. The same workers
    serve both schemes (sample workers in ``batch``, subset hosts in
    ``split``), one CPU each. ``actor_options`` apply when a worker is first
    created.

    Example::

        with ray_session(), WarmActors() as warm:
            for shape in shapes:
                plan_distributed(shape, scheme="split", actors=warm)
    """

    def __init__(self) -> None:
        self.workers: list = []
        self._version = 0

    def next_version(self) -> int:
        self._version += 1
        return self._version

    def workers_for(self, n: int, options: dict | None = None) -> list:
        """The first ``n`` workers, starting the missing ones with ``options``."""
        if len(self.workers) < n:
            self.workers += start_workers(n - len(self.workers), first_id=len(self.workers),
                                          options=options)
        return self.workers[:n]

    def close(self) -> None:
        """Kill all the actors."""
        kill_actors(self.workers)
        self.workers = []

    def __enter__(self) -> WarmActors:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_warm(actors: WarmActors | None) -> None:
    if actors is not None and not ray.is_initialized():
        # A plan that starts Ray also stops it, and the warm actors with it.
        raise ConfigError("warm actors need a Ray connection that outlives the plan: "
                          "use them inside ray_session() (or after ray.init())")
