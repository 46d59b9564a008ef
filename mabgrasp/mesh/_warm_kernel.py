"""The child process of :mod:`mabgrasp.mesh.warmup`: ``python -m
mabgrasp.mesh._warm_kernel`` compiles and caches the reward kernel."""

from __future__ import annotations

__all__ = ["compile_kernel"]


def compile_kernel() -> None:
    """Compile and cache the reward kernel on a small synthetic model whose
    kernel inputs have the types of any model's (a sphere's SDF, shape field
    on, two candidate grasps)."""
    import numpy as np

    from mabgrasp.mesh.candidates import Candidates
    from mabgrasp.mesh.config import MeshConfig
    from mabgrasp.mesh.field import build_field
    from mabgrasp.mesh.grippers import load_gripper
    from mabgrasp.mesh.model import MeshGraspModel
    from mabgrasp.mesh.sdf import SdfGrid

    cfg = MeshConfig()
    n, cell = 12, 0.006
    origin = np.full(3, -0.5 * cell * (n - 1))
    x = origin[0] + cell * np.arange(n)
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    sdf = SdfGrid(values=(r - 0.02).astype(np.float32), origin=origin, cell=cell)
    hi = origin + cell * (n - 1)
    field = build_field(
        origin,
        hi,
        np.array([[0.02, 0.0, 0.0]]),
        sensor_noise=cfg.sensor_noise,
        shape_noise=cfg.shape_noise,
        length_scale=cfg.length_scale,
    )
    axes = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    cand = Candidates(
        centers=np.zeros((2, 3)),
        axes=axes,
        approaches=np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]),
        contacts=np.zeros((2, 2, 3)),
        normals=np.zeros((2, 2, 3)),
    )
    model = MeshGraspModel(
        None,  # type: ignore[arg-type]  # the kernel never reads the mesh
        cfg,
        load_gripper(cfg.gripper),
        sdf,
        field,
        cand,
        np.zeros(3),
        np.zeros((0, 3)),
    )
    model.sampler(0).pull(np.array([0, 1]), np.array([0, 0]))


if __name__ == "__main__":
    compile_kernel()
