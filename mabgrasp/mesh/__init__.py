"""3D parallel-jaw grasp planning on triangle meshes (issue 23).

``mabgrasp.mesh.model.build(path, cfg)`` returns a
:class:`~mabgrasp.mesh.model.MeshGraspModel` (the grasp-model contract);
:class:`~mabgrasp.mesh.config.MeshConfig` holds every setting. Submodules are
imported on use, so importing this package costs nothing.
"""

__all__: list[str] = []
