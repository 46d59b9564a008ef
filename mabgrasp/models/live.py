"""A model's rewards inside numba: what the planner's live fused loop calls.

A reward source that can evaluate the reward of one (arm, pull) inside numba
declares it (:class:`~mabgrasp.models.contract.LiveRewards`): its
``live_rewards()`` returns its evaluator's inputs as one ``NamedTuple``,
current as of the call, whose class the model has registered here with a numba
function

    ``reward(inputs, arm, j) -> int``: the reward (0 or 1) of the ``j``-th
    pull of ``arm`` (the source's own arm id), or -1 where it cannot be had
    inside numba now (the caller then pulls in Python and asks again).

The loop (:func:`mabgrasp.planning.fused.run_live`) calls ``live_reward.fn``,
so it imports no model: the planar model registers its shape-grid evaluator
(:mod:`mabgrasp.planar.quality.reward`), a 3D model would register its own.
"""

from __future__ import annotations

from mabgrasp.typed_dispatch import TypedDispatch

__all__ = ["live_reward"]

#: ``live_reward.fn(inputs, arm, j) -> int`` (0, 1, or -1: not available) in numba code.
live_reward = TypedDispatch("live_reward", ("arm", "j"), "int")
