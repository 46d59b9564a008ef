"""Reading a triangle mesh into metres, with one-line errors for bad input.

Meshes are read with trimesh (Dawson-Haggerty et al., https://trimesh.org). A
file's face count is read from its header (PLY, OFF, binary STL) or counted
(OBJ, ASCII STL) before the mesh is loaded, so a mesh too large for the grid
and the candidate sampler is refused by an estimate of what it would take,
not by running out of memory.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mabgrasp.errors import MeshError

__all__ = ["BYTES_PER_FACE", "Mesh", "count_faces", "load_mesh", "mesh_from_arrays"]

#: Peak bytes per face while loading and building the model: trimesh's arrays
#: (vertices, faces, normals, edges and their caches, ~150 B) and mabgrasp's
#: triangle copies in grid units (72 B) and candidate areas, rounded up.
BYTES_PER_FACE = 400

#: Extents above this (m) are taken for millimetres (no graspable object is 2 m).
MAX_EXTENT_M = 2.0


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in metres.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    name : str
        The file's stem or a given name.
    digest : str
        sha256 of the vertex and face bytes (after scaling).
    """

    vertices: np.ndarray = field(repr=False)
    faces: np.ndarray = field(repr=False)
    name: str = "mesh"
    digest: str = ""

    @property
    def extent(self) -> np.ndarray:
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    def face_normals(self) -> np.ndarray:
        """Unit face normals ((F, 3); zero for degenerate faces) and twice the areas."""
        t = self.vertices[self.faces]
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        a = np.linalg.norm(n, axis=1)
        return n / np.maximum(a, 1e-300)[:, None], a


def count_faces(path: Path) -> int | None:
    """The face count a file declares (PLY, OFF, binary STL) or holds (OBJ,
    ASCII STL), without loading it; None if the format gives no cheap count."""
    suffix = path.suffix.lower()
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
            if suffix == ".ply":
                for line in head.split(b"\n"):
                    parts = line.split()
                    if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
                        return int(parts[2])
                    if line.strip() == b"end_header":
                        break
                return None
            if suffix == ".off":
                lines = [ln for ln in head.split(b"\n") if ln.strip() and not ln.startswith(b"#")]
                nums = (
                    lines[1].split()
                    if lines and lines[0].strip() == b"OFF"
                    else lines[0][3:].split()
                )
                return int(nums[1])
            if suffix == ".stl" and not head.lstrip().startswith(b"solid"):
                return int(np.frombuffer(head[80:84], dtype="<u4")[0]) if len(head) >= 84 else None
            if suffix in (".obj", ".stl"):
                # Count line starts; a two-byte tail carried between chunks
                # cannot hold a whole match, so none is counted twice.
                key = b"\nf " if suffix == ".obj" else b"facet"
                fh.seek(0)
                n, tail = 0, b"\n"
                while chunk := fh.read(1 << 22):
                    buf = tail + chunk
                    n += buf.count(key) if suffix == ".obj" else chunk.count(key)
                    tail = buf[-2:]
                return n
    except (OSError, ValueError, IndexError):
        return None
    return None


def load_mesh(path: str | Path, *, scale: float = 1.0, max_faces: int = 2_000_000) -> Mesh:
    """Read a mesh file (OBJ, STL, PLY, OFF, GLB) into metres.

    Parameters
    ----------
    path : str or Path
    scale : float
        Factor applied to the coordinates (0.001 for a mesh in millimetres).
    max_faces : int
        Largest face count accepted (``BYTES_PER_FACE`` bytes each).

    Returns
    -------
    Mesh

    Raises
    ------
    MeshError
        One line naming the file: missing, not a mesh, too many faces, a point
        cloud, empty, non-finite vertices, or millimetres.
    """
    try:
        import trimesh
    except ImportError:  # pragma: no cover - a declared dependency
        raise MeshError("reading meshes needs trimesh: pip install trimesh") from None
    p = Path(path)
    if not p.is_file():
        raise MeshError(f"mesh file not found: {p}")
    declared = count_faces(p)
    if declared is not None and declared > max_faces:
        raise MeshError(
            f"{p.name}: {declared:,} faces would take ~{declared * BYTES_PER_FACE / 2**30:.1f} GiB "
            f"(limit {max_faces:,} faces); simplify the mesh first"
        )
    try:
        loaded = trimesh.load(str(p), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise MeshError(
            f"{p.name} is not a readable mesh: {type(exc).__name__}: "
            f"{' '.join(str(exc).split())[:160]}"
        ) from None
    faces = getattr(loaded, "faces", None)
    verts = getattr(loaded, "vertices", None)
    if verts is None:
        raise MeshError(f"{p.name} is not a mesh")
    if faces is None or len(faces) == 0:
        what = "a point cloud" if verts is not None and len(verts) else "empty"
        raise MeshError(f"{p.name} has no faces ({what}): a triangle mesh is needed")
    return mesh_from_arrays(
        np.asarray(verts), np.asarray(faces), name=p.stem, scale=scale, max_faces=max_faces
    )


def mesh_from_arrays(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    name: str = "mesh",
    scale: float = 1.0,
    max_faces: int = 2_000_000,
) -> Mesh:
    """A :class:`Mesh` of vertex and face arrays, checked as :func:`load_mesh` does.

    Parameters
    ----------
    vertices : (V, 3) float
        Positions in the file's units (times ``scale`` gives metres).
    faces : (F, 3) int
    name : str
    scale : float
    max_faces : int

    Returns
    -------
    Mesh
    """
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
        raise MeshError(f"{name}: faces must be a non-empty (F, 3) array, got shape {f.shape}")
    if f.shape[0] > max_faces:
        raise MeshError(f"{name}: {f.shape[0]:,} faces exceed the limit of {max_faces:,}")
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise MeshError(f"{name}: vertices must be a (V >= 3, 3) array, got shape {v.shape}")
    if not np.isfinite(v).all():
        bad = int((~np.isfinite(v)).any(axis=1).sum())
        raise MeshError(f"{name}: {bad} vertices are NaN or infinite")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise MeshError(f"{name}: face indices out of range [0, {v.shape[0]})")
    v = np.ascontiguousarray(v * float(scale))
    used = v[np.unique(f)]
    ext = used.max(axis=0) - used.min(axis=0)
    if not ext.max() > 0:
        raise MeshError(f"{name}: the mesh is a single point (zero extent)")
    if ext.max() > MAX_EXTENT_M:
        raise MeshError(
            f"{name}: extent {ext.max():.4g} m looks like millimetres, not metres; "
            f"set --mesh-scale 0.001 (mesh.scale)"
        )
    t = v[f]
    area2 = np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    if not (area2 > 0).any():
        raise MeshError(f"{name}: every face is degenerate (zero area)")
    f = np.ascontiguousarray(f[area2 > 0])
    digest = hashlib.sha256(v.tobytes() + f.tobytes()).hexdigest()
    return Mesh(vertices=v, faces=f, name=name, digest=digest)
