"""Grasp models: what every layer above a model may know about it.

A grasp model turns one object (a silhouette today, a mesh next) into ``K``
candidate grasps whose rewards can be sampled. The bandits, the planner, the
Ray schemes, datasets, the store and jobs see a model only through
:class:`~mabgrasp.models.contract.GraspModel` and pick one with
:func:`~mabgrasp.models.registry.build_model`.
"""

from mabgrasp.models.contract import ArmFeatures, GraspModel, RewardSource, model_of

__all__ = ["ArmFeatures", "GraspModel", "RewardSource", "model_of"]
