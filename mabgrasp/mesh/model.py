"""The 3D grasp model on triangle meshes: the second implementation of the
grasp-model contract (:mod:`mabgrasp.models.contract`).

``build(spec, cfg)`` reads a mesh file (or takes a :class:`~mabgrasp.mesh.loading.Mesh`),
builds its signed-distance grid, the simulated camera's observation and the
shape field, samples antipodal candidates and returns a
:class:`MeshGraspModel`; ``model.sampler(seed)`` gives the reward source the
planner pulls.

Output frame and conventions (``grasp(arm)``): the mesh's own frame, metres.
``rotation`` is 3 x 3 with columns (closing axis, approach, closing axis x
approach), a right-handed frame; ``quaternion`` is the same rotation as
``[w, x, y, z]`` (scalar first, Hamilton convention, ``w >= 0``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mabgrasp.errors import ConfigError
from mabgrasp.mesh.camera import observed_points
from mabgrasp.mesh.candidates import Candidates, grasp_geometry, sample_candidates
from mabgrasp.mesh.config import MeshConfig
from mabgrasp.mesh.field import ShapeField, build_field
from mabgrasp.mesh.grippers import Gripper, load_gripper
from mabgrasp.mesh.kernel import CLOSURE_LP, CLOSURE_NGUYEN, MeshKernel
from mabgrasp.mesh.loading import Mesh, load_mesh
from mabgrasp.mesh.sampler import MeshRewardSampler
from mabgrasp.mesh.sdf import SdfGrid, build_sdf
from mabgrasp.models.contract import ArmFeatures, GraspModel
from mabgrasp.models.registry import kind_results_tag

__all__ = ["MeshGraspModel", "build", "quaternion_wxyz"]


def quaternion_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (``w >= 0``) of rotation matrix ``r``
    (Shepperd's method: the largest of the four squares first, for accuracy)."""
    t = np.trace(r)
    d = np.array([t, r[0, 0], r[1, 1], r[2, 2]])
    i = int(np.argmax(d))
    if i == 0:
        w = 0.5 * np.sqrt(1.0 + t)
        q = np.array(
            [
                w,
                (r[2, 1] - r[1, 2]) / (4 * w),
                (r[0, 2] - r[2, 0]) / (4 * w),
                (r[1, 0] - r[0, 1]) / (4 * w),
            ]
        )
    else:
        a = i - 1
        b, c = (a + 1) % 3, (a + 2) % 3
        s = 0.5 * np.sqrt(1.0 + r[a, a] - r[b, b] - r[c, c])
        q = np.empty(4)
        q[1 + a] = s
        q[0] = (r[c, b] - r[b, c]) / (4 * s)
        q[1 + b] = (r[b, a] + r[a, b]) / (4 * s)
        q[1 + c] = (r[c, a] + r[a, c]) / (4 * s)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


class MeshGraspModel(GraspModel):
    """Candidate parallel-jaw grasps on one mesh and their reward model.

    Parameters
    ----------
    mesh : Mesh
    config : MeshConfig
    gripper : Gripper
    sdf : SdfGrid
        Mean signed distance.
    shape_field : ShapeField or None
        Shape uncertainty (None: the exact mesh).
    candidates : Candidates
    com : (3,) float64
        Centre of the object-pose rotation (m): the centroid of the SDF's
        inside nodes (robust to open scans, unlike a mesh volume).
    observed : (P, 3) float64
        The camera's surface points.
    """

    kind = "mesh"

    def __init__(
        self,
        mesh: Mesh,
        config: MeshConfig,
        gripper: Gripper,
        sdf: SdfGrid,
        shape_field: ShapeField | None,
        candidates: Candidates,
        com: np.ndarray,
        observed: np.ndarray,
    ) -> None:
        self.mesh = mesh
        self.config = config
        self.gripper = gripper
        self.sdf = sdf
        self.shape_field = shape_field
        self.candidates = candidates
        self.com = np.asarray(com, dtype=np.float64)
        self.observed = observed
        # n_grasps asked of the candidate sampler (set by build; 0: given grasps).
        self._requested = 0

    @property
    def n_arms(self) -> int:
        return len(self.candidates)

    @property
    def requested_arms(self) -> int:
        """``n_grasps`` of the build (more than :attr:`n_arms` when the antipodal
        sampler ran dry); ``n_arms`` for a model of given grasps."""
        return max(self.n_arms, self._requested)

    def grip_array(self) -> np.ndarray:
        """``half_open, min_width, pad_width, pad_height, finger_length, reach,
        pad_depth`` (m), as :func:`~mabgrasp.mesh.jaws.close_jaws` takes them."""
        g = self.gripper
        reach = float(np.linalg.norm(np.asarray(self.sdf.shape) * self.sdf.cell))
        return np.array(
            [
                0.5 * g.max_width,
                g.min_width,
                g.pad_width,
                g.pad_height,
                g.finger_length,
                reach,
                g.pad_depth,
            ]
        )

    def pack_kernel(self, key: np.uint64, crn: bool) -> MeshKernel:
        """The kernel inputs of this model under stream key ``key``."""
        cfg, f, s = self.config, self.shape_field, self.sdf
        c = self.candidates
        return MeshKernel(
            sdf=s.values,
            origin=np.asarray(s.origin, float),
            cell=float(s.cell),
            hi=s.origin + s.cell * (np.asarray(s.shape, float) - 1.0),
            has_field=f is not None,
            f_origin=np.asarray(f.origin if f is not None else np.zeros(3), float),
            f_cell=float(f.cell if f is not None else 1.0),
            centers=c.centers,
            axes=c.axes,
            approaches=c.approaches,
            key=np.uint64(key),
            crn=bool(crn),
            com=self.com,
            sigma_t=cfg.sigma_t,
            sigma_r=cfg.sigma_r,
            sigma_gt=cfg.sigma_grasp_t,
            sigma_gr=cfg.sigma_grasp_r,
            mu_mean=cfg.mu_mean,
            mu_std=cfg.mu_std,
            grip=self.grip_array(),
            facets=cfg.friction_cone,
            torsion=cfg.torsion,
            closure=CLOSURE_LP if cfg.closure == "lp" else CLOSURE_NGUYEN,
        )

    def with_grasps(
        self, centers: np.ndarray, axes: np.ndarray, approaches: np.ndarray
    ) -> MeshGraspModel:
        """A copy of this model whose candidates are the given grasps.

        Parameters
        ----------
        centers : (K, 3) float
            Grasp centres (m, mesh frame).
        axes, approaches : (K, 3) float
            Closing axes and approach directions (normalised here; the
            approach is made perpendicular to the axis).

        Returns
        -------
        MeshGraspModel
            Contacts and normals are those on the mean shape (zeros where the
            jaws do not close there).
        """
        c = np.ascontiguousarray(centers, dtype=np.float64).reshape(-1, 3)
        a = np.asarray(axes, dtype=np.float64).reshape(-1, 3)
        b = np.asarray(approaches, dtype=np.float64).reshape(-1, 3)
        if not (c.shape == a.shape == b.shape) or c.shape[0] == 0:
            raise ConfigError("centers, axes and approaches must be (K, 3) arrays of one K >= 1")
        a = a / np.linalg.norm(a, axis=1, keepdims=True)
        b = b - np.sum(a * b, axis=1, keepdims=True) * a
        norm = np.linalg.norm(b, axis=1, keepdims=True)
        if not (norm > 1e-9).all():
            raise ConfigError("an approach is parallel to its closing axis")
        b = b / norm
        geo = grasp_geometry(self.sdf, self.grip_array(), c, a, b)
        cand = Candidates(
            centers=c,
            axes=np.ascontiguousarray(a),
            approaches=np.ascontiguousarray(b),
            contacts=geo[:, :6].reshape(-1, 2, 3).copy(),
            normals=geo[:, 6:].reshape(-1, 2, 3).copy(),
        )
        return MeshGraspModel(
            self.mesh,
            self.config,
            self.gripper,
            self.sdf,
            self.shape_field,
            cand,
            self.com,
            self.observed,
        )

    def sampler(self, seed: int = 0, *, crn: bool = True) -> MeshRewardSampler:
        return MeshRewardSampler(self, seed, crn=crn)

    def features(self) -> ArmFeatures:
        c = self.candidates
        return ArmFeatures(centers=c.centers, axes=c.axes, unit="m", approaches=c.approaches)

    def rotation(self, arm: int) -> np.ndarray:
        """(3, 3) columns: closing axis, approach, their cross product."""
        a = self.candidates.axes[arm]
        b = self.candidates.approaches[arm]
        return np.stack([a, b, np.cross(a, b)], axis=1)

    def grasp(self, arm: int) -> dict[str, Any]:
        k = int(arm)
        if not 0 <= k < self.n_arms:
            raise ConfigError(f"arm must be in [0, {self.n_arms}), got {arm!r}")
        c = self.candidates
        r = self.rotation(k)
        return {
            "frame": "mesh",
            "unit": "m",
            "center": c.centers[k].tolist(),
            "rotation": r.tolist(),
            "quaternion": quaternion_wxyz(r).tolist(),
            "quaternion_convention": "wxyz",
            "axis": c.axes[k].tolist(),
            "approach": c.approaches[k].tolist(),
            "width": float(np.linalg.norm(c.contacts[k, 1] - c.contacts[k, 0])),
            "contacts": c.contacts[k].tolist(),
            "normals": c.normals[k].tolist(),
            "gripper": self.gripper.name,
        }

    def fingerprint(self) -> str:
        payload = json.dumps(
            {
                "model": kind_results_tag("mesh"),
                "mesh": self.mesh.digest,
                "config": self.config.to_dict(),
                "gripper": self.gripper.to_dict(),
            },
            sort_keys=True,
        )
        return hashlib.sha256(payload.encode()).hexdigest()

    @property
    def name(self) -> str:
        return self.mesh.name

    def draw(self, ax: Any, arms: Sequence[int], labels: Sequence[str] | None = None) -> None:
        """The mesh with the grasps ``arms`` (best first, in red) on a 3D axes (a 2D
        one is replaced by a 3D one at its place)."""
        from mabgrasp.mesh.draw import draw_model

        draw_model(self, ax, list(arms), list(labels) if labels is not None else None)

    def plot(self, path: str | Path, result: Any, output: dict[str, Any], spec: Any) -> Path:
        """The mesh with the chosen grasp and, with ``--top``, the top grasps (PNG)."""
        from mabgrasp.pictures import pyplot, save_figure

        fig = pyplot().figure(figsize=(6, 6))
        ax = fig.add_subplot(projection="3d")
        arms = [row["arm"] for row in output.get("top") or []] or [result.best_arm]
        if arms[0] != result.best_arm:
            arms = [result.best_arm, *[a for a in arms if a != result.best_arm]]
        labels = [f"{result.policy}: P_F {result.p_f:.2f}"] + [f"arm {a}" for a in arms[1:]]
        self.draw(ax, arms, labels)
        return save_figure(fig, path)


def _config_of(cfg: Any, options: dict[str, Any]) -> MeshConfig:
    """The settings of a build: ``cfg`` (a MeshConfig, a resolved configuration or
    None for the defaults), or without one :class:`MeshConfig`\\ (**options)."""
    from mabgrasp.config.resolve import ResolvedConfig

    if options:
        if cfg is not None:
            raise ConfigError(f"options {sorted(options)} go with cfg=None only")
        return MeshConfig.from_dict(options)
    if cfg is None:
        return MeshConfig()
    if isinstance(cfg, MeshConfig):
        return cfg
    if isinstance(cfg, ResolvedConfig):
        return cfg.mesh_model()
    raise ConfigError(
        f"a mesh model is built from a MeshConfig or a resolved configuration, "
        f"got {type(cfg).__name__}"
    )


def build(spec: str | Path | Mesh, cfg: Any = None, **options: Any) -> MeshGraspModel:
    """The mesh grasp model of ``spec`` under ``cfg``.

    Parameters
    ----------
    spec : str, Path or Mesh
        A mesh file (OBJ, STL, PLY, OFF, GLB; metres, or scaled by
        ``mesh.scale``) or a loaded mesh.
    cfg : MeshConfig, ResolvedConfig or None
        Settings: a MeshConfig, the ``[mesh]`` section of a resolved
        configuration (with ``[problem]``'s ``n_grasps`` and ``seed``), or None
        for the defaults.
    **options
        Without ``cfg``: :class:`MeshConfig` fields.

    Returns
    -------
    MeshGraspModel

    Raises
    ------
    MeshError
        Unreadable or unusable mesh, bad gripper, or no candidate grasp.
    """
    config = _config_of(cfg, options)
    gripper = load_gripper(config.gripper)
    if isinstance(spec, Mesh):
        mesh = spec
    else:
        mesh = load_mesh(spec, scale=config.scale, max_faces=config.max_faces)
    sdf = build_sdf(mesh.vertices, mesh.faces, grid=config.grid, padding=config.padding)
    inside = np.argwhere(sdf.values < 0)
    if inside.shape[0]:
        com = sdf.origin + sdf.cell * inside.mean(axis=0)
    else:
        com = 0.5 * (mesh.vertices.min(axis=0) + mesh.vertices.max(axis=0))
    observed = observed_points(
        mesh.vertices,
        mesh.faces,
        azimuth=config.camera_azimuth,
        elevation=config.camera_elevation,
        distance=config.camera_distance,
        fov=config.camera_fov,
        pixels=config.camera_pixels,
    )
    field = None
    if config.shape_noise > 0:
        hi = sdf.origin + sdf.cell * (np.asarray(sdf.shape, float) - 1.0)
        field = build_field(
            sdf.origin,
            hi,
            observed,
            sensor_noise=config.sensor_noise,
            shape_noise=config.shape_noise,
            length_scale=config.length_scale,
        )
    model = MeshGraspModel(mesh, config, gripper, sdf, field, None, com, observed)  # type: ignore[arg-type]
    model.candidates = sample_candidates(
        mesh,
        sdf,
        model.grip_array(),
        n_grasps=config.n_grasps,
        n_approaches=config.n_approaches,
        mu=config.candidate_mu,
        seed=config.seed,
    )
    model._requested = config.n_grasps
    return model
