"""Collision geometry of a mesh object: a convex decomposition by CoACD, cached.

MuJoCo collides a mesh geom as its convex hull, which fills a mug's handle
and a bowl's hollow. Two ways round it were measured on the OCRTOC mug
(``blue_cup.ply``: its handle is a 15 mm bar) with two pads closing on the
handle (docs/physics.md, "3D objects"): the hull stops the pads 29 mm apart
(the handle is lost); MuJoCo 4.1's own mesh SDF collision keeps the handle
(15.3 mm) but costs ~0.9 ms a step (~1 s a trial) and ~1 s to compile;
a CoACD decomposition (Wei et al., SIGGRAPH 2022) at ``threshold`` 0.05 keeps
it too (15.4 mm, 34 pieces) at ~13 us a step, after ~25 s of decomposition.
So decompositions are made once per mesh and parameters and kept as ``.npz``
(never pickles) in ``$XDG_CACHE_HOME/mabgrasp/coacd`` (or ``~/.cache``; the
environment variable ``MABGRASP_COACD_CACHE`` names another folder), keyed by
the sha256 of the mesh's vertex and face bytes and of the parameters.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mabgrasp.errors import ConfigError, MissingExtraError, ShapeError, check_int, check_real

__all__ = ["Decomposition", "cache_dir", "decompose"]

#: The install command the missing-CoACD error names (CoACD is in the ``sim`` extra).
COACD_HINT = 'pip install "mabgrasp[sim]"'


@dataclass(frozen=True)
class Decomposition:
    """CoACD's parameters (see its documentation).

    Parameters
    ----------
    threshold : float
        Concavity threshold in ``(0, 1]`` (relative to the mesh's size): lower
        cuts finer.
    max_hulls : int
        Most pieces (-1: no limit).
    resolution : int
        Surface samples of the concavity measure.
    preprocess_resolution : int
        Voxels per side of the manifold remeshing before the cut.
    mcts_iterations, mcts_nodes : int
        Tree-search effort per cut.
    seed : int
        CoACD's random seed (its search is randomised).

    The defaults are CoACD's except for a lighter search (its defaults are
    2000, 50, 150 and 20): on the OCRTOC mug, ~5x faster and the handle kept
    (docs/physics.md, "3D objects").
    """

    threshold: float = 0.05
    max_hulls: int = 48
    resolution: int = 1000
    preprocess_resolution: int = 30
    mcts_iterations: int = 60
    mcts_nodes: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "threshold", check_real("threshold", self.threshold, 0.0, 1.0, low_open=True)
        )
        object.__setattr__(self, "max_hulls", check_int("max_hulls", self.max_hulls, -1))
        if self.max_hulls == 0:
            raise ConfigError("max_hulls must be -1 (no limit) or >= 1")
        for name in ("resolution", "preprocess_resolution", "mcts_iterations", "mcts_nodes"):
            object.__setattr__(self, name, check_int(name, getattr(self, name), 1))
        object.__setattr__(self, "seed", check_int("seed", self.seed, 0))

    def to_dict(self) -> dict:
        return asdict(self)


def cache_dir() -> Path:
    """Where decompositions are kept (see the module docstring)."""
    env = os.environ.get("MABGRASP_COACD_CACHE", "")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "mabgrasp" / "coacd"


def _key(vertices: np.ndarray, faces: np.ndarray, params: Decomposition) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, np.int64).tobytes())
    h.update(json.dumps(params.to_dict(), sort_keys=True).encode())
    return h.hexdigest()


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, params: Decomposition) -> list:
    try:
        import coacd
    except ImportError:
        raise MissingExtraError(
            f"a mesh object's collision geometry needs CoACD, in the 'sim' extra: {COACD_HINT}"
        ) from None
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(vertices, np.float64), np.asarray(faces, np.int64)),
        threshold=params.threshold,
        max_convex_hull=params.max_hulls,
        resolution=params.resolution,
        preprocess_resolution=params.preprocess_resolution,
        mcts_iterations=params.mcts_iterations,
        mcts_nodes=params.mcts_nodes,
        seed=params.seed,
    )
    return [np.asarray(v, np.float64) for v, _ in parts if len(v) >= 4]


def decompose(
    vertices: np.ndarray,
    faces: np.ndarray,
    params: Decomposition | None = None,
    *,
    cache: bool = True,
) -> tuple[np.ndarray, ...]:
    """Convex pieces of a triangle mesh (CoACD), from the cache when there.

    Parameters
    ----------
    vertices : (V, 3) float
        Metres.
    faces : (F, 3) int
    params : Decomposition, optional
    cache : bool
        Read and write :func:`cache_dir`.

    Returns
    -------
    tuple of (n_i, 3) float64
        Each piece's vertices (its convex hull is the collision shape).

    Raises
    ------
    MissingExtraError
        CoACD is not installed.
    ShapeError
        CoACD returned no piece.
    """
    params = params or Decomposition()
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    path = cache_dir() / f"{_key(v, f, params)}.npz"
    if cache and path.is_file():
        try:
            with np.load(path, allow_pickle=False) as z:
                return tuple(z[k] for k in sorted(z.files, key=lambda s: int(s[1:])))
        except (OSError, ValueError):
            pass  # a damaged entry is made again
    pieces = _run_coacd(v, f, params)
    if not pieces:
        raise ShapeError("the convex decomposition of the mesh has no piece")
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
        np.savez(tmp, **{f"p{i}": p for i, p in enumerate(pieces)})
        os.replace(tmp, path)  # atomic: concurrent workers never read half a file
    return tuple(pieces)
