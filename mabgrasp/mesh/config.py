"""Every setting of the 3D grasp model, in one frozen, validated dataclass.

Defaults and their sources:

- ``grid = 100``, ``padding = 5``: Dex-Net 1.0's SDF (Mahler et al., ICRA 2016,
  100^3 nodes, 5 cells of padding); here the longest side has 100 nodes.
- ``sigma_t = 0.005`` m, ``sigma_r = 0.1`` rad, friction ``N(0.5, 0.1)``:
  Dex-Net 1.0's object-pose and friction uncertainty.
- ``sigma_grasp_t = 0.0025`` m, ``sigma_grasp_r = 0.05`` rad: gripper pose
  noise (mabgrasp's choice: half the object's, a calibrated arm's error).
- ``sensor_noise = 0.0005`` m: a structured-light depth sensor at ~0.5 m.
- ``shape_noise = 0.002`` m, ``length_scale = 0.015`` m: the standard
  deviation of the SDF where the camera saw nothing and its correlation length
  (GPIS in the spirit of Laskey et al.; ``shape_noise = 0`` is the exact
  mesh, Dex-Net 1.0's setting). The field's slope, which tilts the contact
  normals, has standard deviation ``shape_noise / length_scale`` per axis
  (0.13, ~8 deg, against the 27 deg friction cone at mu = 0.5); 3 mm over
  10 mm tilted normals by ~17 deg and halved the mean P_F on blue_cup
  (0.51 -> 0.28).
- camera: azimuth 45 deg, elevation 30 deg, 0.5 m from the mesh's centre, 60 deg
  field of view, 320 x 240 pixels: a wrist or head camera looking down at the
  object from one side.
- ``friction_cone = 8`` facets, ``torsion = 0.005`` m (soft-finger torsional
  friction, moment <= torsion * mu * normal force; Dex-Net's soft-finger model).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from mabgrasp.errors import ConfigError, check_int, check_real
from mabgrasp.rng import check_seed

__all__ = ["MeshConfig"]

_CLOSURES = ("lp", "nguyen")


@dataclass(frozen=True)
class MeshConfig:
    """Settings of :class:`mabgrasp.mesh.model.MeshGraspModel` (lengths in metres).

    Attributes
    ----------
    grid : int
        SDF nodes along the mesh's longest side (>= 16).
    padding : int
        SDF cells beyond the bounding box on every side (>= 2).
    scale : float
        Factor applied to the mesh's coordinates on load (0.001 for millimetres).
    max_faces : int
        Meshes with more faces are refused before loading (memory estimate).
    camera_azimuth, camera_elevation : float
        Viewpoint of the simulated depth camera (deg) about the mesh centre.
    camera_distance : float
        Camera distance from the mesh centre (m).
    camera_fov : float
        Vertical field of view (deg).
    camera_pixels : int
        Image width in pixels (height is 3/4 of it).
    sensor_noise : float
        SDF standard deviation on surface the camera saw (m).
    shape_noise : float
        SDF standard deviation far from any observed surface (m); 0 turns shape
        uncertainty off.
    length_scale : float
        Correlation length of the shape field (m).
    sigma_t, sigma_r : float
        Object-pose noise: translation per axis (m) and rotation-vector
        components (rad), about the centre of mass.
    sigma_grasp_t, sigma_grasp_r : float
        Gripper-pose noise, likewise, about the grasp centre.
    mu_mean, mu_std : float
        Friction coefficient law ``N(mu_mean, mu_std)`` truncated at 0.
    friction_cone : int
        Facets of the linearised friction cone.
    torsion : float
        Soft-finger torsional friction radius (m).
    closure : str
        ``"lp"`` (exact wrench-hull test) or ``"nguyen"`` (the antipodal reading).
    gripper : str
        Preset name or a TOML/JSON gripper file.
    n_grasps : int
        Candidate grasps ``K``.
    n_approaches : int
        Approach directions tried around each sampled axis.
    candidate_mu : float
        Friction coefficient of the candidate sampler's cones.
    seed : int
        Seed of the candidate sampler.
    """

    grid: int = 100
    padding: int = 5
    scale: float = 1.0
    max_faces: int = 2_000_000
    camera_azimuth: float = 45.0
    camera_elevation: float = 30.0
    camera_distance: float = 0.5
    camera_fov: float = 60.0
    camera_pixels: int = 320
    sensor_noise: float = 0.0005
    shape_noise: float = 0.002
    length_scale: float = 0.015
    sigma_t: float = 0.005
    sigma_r: float = 0.1
    sigma_grasp_t: float = 0.0025
    sigma_grasp_r: float = 0.05
    mu_mean: float = 0.5
    mu_std: float = 0.1
    friction_cone: int = 8
    torsion: float = 0.005
    closure: str = "lp"
    gripper: str = "robotiq-2f85"
    n_grasps: int = 1000
    n_approaches: int = 4
    candidate_mu: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        ints = {
            "grid": 16,
            "padding": 2,
            "max_faces": 1,
            "camera_pixels": 16,
            "friction_cone": 3,
            "n_grasps": 1,
            "n_approaches": 1,
        }
        for name, low in ints.items():
            object.__setattr__(self, name, check_int(f"mesh.{name}", getattr(self, name), low))
        if self.friction_cone > 32:
            raise ConfigError(f"mesh.friction_cone must be <= 32, got {self.friction_cone}")
        if self.n_grasps > 1_000_000:
            raise ConfigError(f"mesh.n_grasps must be <= 1000000, got {self.n_grasps}")
        if 2 * self.padding >= self.grid - 2:
            raise ConfigError(f"mesh.padding {self.padding} leaves no room in grid {self.grid}")
        reals = {
            "scale": (0.0, None, True),
            "camera_azimuth": (-360.0, 360.0, False),
            "camera_elevation": (-90.0, 90.0, False),
            "camera_distance": (0.0, None, True),
            "camera_fov": (1.0, 170.0, False),
            "sensor_noise": (0.0, None, False),
            "shape_noise": (0.0, None, False),
            "length_scale": (0.0, None, True),
            "sigma_t": (0.0, None, False),
            "sigma_r": (0.0, None, False),
            "sigma_grasp_t": (0.0, None, False),
            "sigma_grasp_r": (0.0, None, False),
            "mu_mean": (0.0, None, False),
            "mu_std": (0.0, None, False),
            "torsion": (0.0, None, True),
            "candidate_mu": (0.0, None, True),
        }
        for name, (low, high, open_low) in reals.items():
            v = check_real(f"mesh.{name}", getattr(self, name), low, high, low_open=open_low)
            object.__setattr__(self, name, v)
        if self.shape_noise > 0 and self.sensor_noise > self.shape_noise:
            raise ConfigError(
                f"mesh.sensor_noise {self.sensor_noise:g} must not exceed "
                f"mesh.shape_noise {self.shape_noise:g}"
            )
        if self.closure not in _CLOSURES:
            raise ConfigError(f"mesh.closure must be one of {_CLOSURES}, got {self.closure!r}")
        if not isinstance(self.gripper, str) or not self.gripper:
            raise ConfigError(f"mesh.gripper must be a preset name or a file, got {self.gripper!r}")
        object.__setattr__(self, "seed", check_seed(self.seed, "mesh.seed"))

    def to_dict(self) -> dict[str, Any]:
        """Plain values, TOML-ready (``from_dict(to_dict())`` is the same config)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MeshConfig:
        """The config of a mapping of fields; unknown keys are an error naming them."""
        if not isinstance(data, dict):
            raise ConfigError(f"mesh settings must be a table, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown mesh settings {unknown} (known: {sorted(known)})")
        return cls(**data)

    def replace(self, **changes: Any) -> MeshConfig:
        """A copy with ``changes`` applied (validated again)."""
        return MeshConfig(**{**self.to_dict(), **changes})
