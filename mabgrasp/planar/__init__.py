"""The planar grasp model (Laskey et al., CASE 2015): silhouettes, GPIS, 2D force closure.

An image or a built-in shape becomes a :class:`~mabgrasp.planar.problem.GraspProblem`
(observation → GPIS → candidate grasps), whose
:class:`~mabgrasp.planar.sampler.RewardSampler` pulls arms. It implements
:class:`~mabgrasp.models.contract.GraspModel`; the layers above reach it only
through :func:`mabgrasp.models.registry.build_model`.
"""
