"""Physics checks of many plans as Ray tasks (``mabgrasp simulate STORE --ray``).

One task rebuilds one plan's grasp problem and runs its trials
(:func:`mabgrasp.physics.plans.simulate_plan`). A plan's trials are a pure
function of the plan, its seed and the trial config, so the answer is the same
on any node, for any worker count and after a retry; answers come back in the
plans' order.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from mabgrasp.distributed.tasks import DEFAULT_RETRIES, TaskFailure, TaskRunner
from mabgrasp.errors import MabgraspError, one_line

__all__ = ["SimulationTask", "simulate_many", "simulate_task"]


@dataclass(frozen=True)
class SimulationTask:
    """One plan to check (driver to worker).

    Attributes
    ----------
    index : int
        Position in the input.
    plan : dict
        :func:`mabgrasp.physics.plans.read_plans` entry.
    trials : int
    seed : int or None
        Seed of the draws (None: the plan's).
    config : TrialConfig or None
    allow_changed : bool
    """

    index: int
    plan: dict
    trials: int
    seed: int | None
    config: object
    allow_changed: bool


def simulate_task(task: SimulationTask) -> dict:
    """The body of a task: the plan with ``simulated``, or ``{shape, error}``."""
    from mabgrasp.physics.plans import simulate_plan

    if "error" in task.plan:
        return {"shape": task.plan["shape"], "error": task.plan["error"]}
    try:
        return simulate_plan(
            task.plan,
            task.trials,
            seed=task.seed,
            config=task.config,
            allow_changed=task.allow_changed,
        )
    except MabgraspError as exc:  # one bad plan never stops a store
        return {"shape": task.plan["shape"], "error": one_line(str(exc), 300)}


def simulate_many(
    plans: list[dict],
    trials: int,
    *,
    seed: int | None = None,
    config=None,
    allow_changed: bool = False,
    address: str | None = None,
    workers: int | None = None,
    max_retries: int = DEFAULT_RETRIES,
) -> Iterator[dict]:
    """Check every plan as a Ray task; yield the answers in the plans' order.

    Parameters
    ----------
    plans : list of dict
        :func:`mabgrasp.physics.plans.read_plans`.
    trials : int
    seed : int, optional
    config : TrialConfig, optional
    allow_changed : bool
    address : str, optional
        Ray cluster to join (default: this process's connection, else a local one).
    workers : int, optional
        Plans checked at once (default: the cluster's CPUs).
    max_retries : int

    Yields
    ------
    dict
        As :func:`simulate_task` returns; a task lost beyond its retries gives
        ``{shape, error}``.
    """
    run = TaskRunner(address, workers=workers, max_retries=max_retries)
    done: dict[int, dict] = {}
    nxt = 0
    try:
        tasks = (
            SimulationTask(i, p, trials, seed, config, allow_changed) for i, p in enumerate(plans)
        )
        for task, value in run.imap_unordered(simulate_task, tasks):
            if isinstance(value, TaskFailure):
                value = {
                    "shape": task.plan["shape"],
                    "error": one_line(value.error or value.error_type, 300),
                }
            done[task.index] = value
            while nxt in done:
                yield done.pop(nxt)
                nxt += 1
    finally:
        run.close()
