"""Placement groups: the CPUs of a plan's worker actors, reserved before they start.

Every worker actor computes, so each reserves what it uses: one bundle per
worker (``{"CPU": 1}`` unless its options ask for more, e.g. a custom
resource), in one Ray placement group created and waited for *before* any of
those actors is started (:func:`reserve`). The actors are then scheduled into
it, worker ``i`` into bundle ``i`` (:func:`bundle_strategy`); a restarted
worker keeps its scheduling strategy, so it comes back in its own bundle,
and when a node dies Ray moves that node's bundles to a node with room and
the workers restart there. :func:`release` gives the CPUs back.

Why ``PACK`` by default (:data:`DEFAULT_STRATEGY`): it puts the bundles on as
few nodes as it can, but unlike ``STRICT_PACK`` it still spreads them when one
node is too small, so any cluster with the CPUs can hold a plan (the
feasibility of the ``SPREAD`` scheduling the workers had before). Workers on
one node share its object store, so the reward source the driver puts once
travels to each node once rather than once per worker, and whole nodes stay
free for other plans and dataset tasks. The answer never depends on where
the workers run (rewards are a function of seed, arm and pull index), and a
node lost under ``PACK`` takes more workers with it but no result: the pool
re-sends their batches.

Why a group rather than each actor asking for its CPU: Ray starts actors one
by one as CPUs free up, so on a cluster too small or too busy a plan would
hang with some workers started and holding CPUs. A group is reserved whole or
not at all: :func:`reserve` fails at once with :class:`PlacementError` when
the cluster as it is can never hold it, and after ``timeout_s`` when it is
only busy, and then leaves nothing reserved or pending.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import ray
from ray.util.placement_group import PlacementGroup, placement_group, remove_placement_group
from ray.util.scheduling_strategies import PlacementGroupSchedulingStrategy

from mabgrasp.errors import ConfigError, PlacementError, check_int, check_real

__all__ = ["DEFAULT_STRATEGY", "STRATEGIES", "bundle_strategy", "check_strategy",
           "release", "reserve", "worker_bundle"]

#: Ray's placement strategies.
STRATEGIES = ("PACK", "SPREAD", "STRICT_PACK", "STRICT_SPREAD")
#: The strategy of a plan's workers (see the module docstring).
DEFAULT_STRATEGY = "PACK"
#: Seconds between checks of a pending group against the cluster.
_POLL_S = 0.2
#: Actor options that would take a worker out of its bundle.
_PLACEMENT_KEYS = ("scheduling_strategy", "placement_group", "placement_group_bundle_index",
                   "placement_group_capture_child_tasks")


def check_strategy(strategy: str) -> str:
    """``strategy`` if it is one of :data:`STRATEGIES`, else :class:`ConfigError`."""
    if strategy not in STRATEGIES:
        raise ConfigError(f"placement strategy must be one of {', '.join(STRATEGIES)}, "
                          f"got {strategy!r}")
    return strategy


def worker_bundle(options: Mapping | None) -> dict[str, float]:
    """The bundle one worker with Ray ``options`` reserves.

    ``num_cpus`` (default 1, must be > 0: a worker computes), ``num_gpus``,
    ``memory`` and custom ``resources`` become the bundle's resources, so the
    actor fits the bundle it is scheduled into.

    Raises
    ------
    ConfigError
        ``num_cpus`` is 0 or not a number, or ``options`` choose the
        placement themselves (``scheduling_strategy``, ``placement_group``).
    """
    opts = dict(options or {})
    for key in _PLACEMENT_KEYS:
        if key in opts:
            raise ConfigError(f"actor options may not set {key}: every worker is placed in "
                              f"its bundle of the plan's placement group")
    bundle = {"CPU": check_real("num_cpus", opts.get("num_cpus", 1), 0.0, low_open=True)}
    extra = [("GPU", "num_gpus", opts.get("num_gpus")), ("memory", "memory", opts.get("memory"))]
    extra += [(k, f"resources.{k}", v) for k, v in dict(opts.get("resources") or {}).items()]
    for name, option, value in extra:
        if value is not None and check_real(option, value, 0.0) > 0:
            bundle[name] = float(value)
    return bundle


def reserve(n: int, bundle: Mapping[str, float], *, timeout_s: float,
            strategy: str = DEFAULT_STRATEGY, what: str = "worker actors") -> PlacementGroup:
    """A placement group of ``n`` copies of ``bundle``, created and ready.

    Parameters
    ----------
    n : int
        Bundles (one per worker).
    bundle : mapping
        Resources of each (:func:`worker_bundle`).
    timeout_s : float
        How long a cluster that could hold the group may take to free it.
    strategy : str
        One of :data:`STRATEGIES`.
    what : str
        What the group is for, in messages (``"3 worker actors"``).

    Returns
    -------
    PlacementGroup

    Raises
    ------
    PlacementError
        The cluster can never hold the group as it is (at once), or did not
        free it within ``timeout_s``; the pending group is removed.
    """
    n = check_int("bundles", n, 1)
    timeout_s = check_real("timeout_s", timeout_s, 0.0, low_open=True)
    bundles = [dict(bundle) for _ in range(n)]
    pg = placement_group(bundles, strategy=check_strategy(strategy))
    try:
        _wait(pg, bundles, strategy, timeout_s, what)
    except BaseException:
        release(pg)
        raise
    return pg


def _wait(pg: PlacementGroup, bundles: list[dict], strategy: str, timeout_s: float,
          what: str) -> None:
    ready = pg.ready()
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        done, _ = ray.wait([ready], timeout=max(0.0, min(_POLL_S, left)))
        if done:
            return
        short = _shortfall(bundles, strategy, what)
        if short is not None:
            raise PlacementError(short)
        if time.monotonic() >= deadline:
            free = float(ray.available_resources().get("CPU", 0.0))
            total = float(ray.cluster_resources().get("CPU", 0.0))
            raise PlacementError(
                f"timed out after {timeout_s:g} s reserving {len(bundles)} x {_text(bundles[0])} "
                f"({strategy}) for {what}: the Ray cluster has {free:g} of {total:g} CPUs free")


def _shortfall(bundles: list[dict], strategy: str, what: str) -> str | None:
    """Why the cluster's live nodes, empty, could never hold ``bundles`` (None if they could)."""
    nodes = [dict(n.get("Resources") or {}) for n in ray.nodes() if n.get("Alive")]
    need: dict[str, float] = {}
    for b in bundles:
        for k, v in b.items():
            need[k] = need.get(k, 0.0) + v
    have = {k: sum(node.get(k, 0.0) for node in nodes) for k in need}
    for k, v in need.items():
        if have[k] < v:
            unit = "CPUs" if k == "CPU" else repr(k)
            return (f"the Ray cluster has {have[k]:g} {unit}; {what} need {v:g} "
                    f"({_text(bundles[0])} each)")

    def fit(node: dict, b: dict) -> bool:
        return all(node.get(k, 0.0) >= v for k, v in b.items())

    if strategy == "STRICT_PACK":
        if not any(fit(node, need) for node in nodes):
            return f"no node of the Ray cluster holds {_text(need)} for {what} (STRICT_PACK)"
    elif strategy == "STRICT_SPREAD":
        if sum(fit(node, bundles[0]) for node in nodes) < len(bundles):
            return (f"the Ray cluster has fewer than {len(bundles)} nodes that hold "
                    f"{_text(bundles[0])} for {what} (STRICT_SPREAD)")
    elif not any(fit(node, bundles[0]) for node in nodes):
        return f"no node of the Ray cluster holds {_text(bundles[0])} for {what}"
    return None


def _text(bundle: Mapping[str, float]) -> str:
    return "{" + ", ".join(f"{k}: {v:g}" for k, v in bundle.items()) + "}"


def bundle_strategy(pg: PlacementGroup, index: int) -> PlacementGroupSchedulingStrategy:
    """The scheduling strategy of the actor in bundle ``index`` of ``pg``."""
    return PlacementGroupSchedulingStrategy(placement_group=pg,
                                            placement_group_bundle_index=int(index))


def release(pg: PlacementGroup | None) -> None:
    """Remove ``pg`` (its actors die with it); None, or Ray already gone, is skipped."""
    if pg is None:
        return
    try:
        remove_placement_group(pg)
    except Exception:  # Ray is shutting down, or the group is already gone
        pass
