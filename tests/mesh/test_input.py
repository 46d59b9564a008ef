"""Bad input gets one-line mabgrasp errors; the config round-trips through TOML."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
import trimesh

from mabgrasp.errors import ConfigError, MeshError
from mabgrasp.mesh.config import MeshConfig
from mabgrasp.mesh.grippers import GRIPPERS, load_gripper
from mabgrasp.mesh.loading import load_mesh, mesh_from_arrays
from mabgrasp.mesh.model import build


def _one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 300
    return msg


def test_not_a_mesh(tmp_path):
    p = tmp_path / "notes.ply"
    p.write_text("hello, I am not a mesh\n")
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert "notes.ply" in _one_line(e)


def test_missing_file(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        load_mesh(tmp_path / "nope.obj")


def test_empty_mesh_and_point_cloud(tmp_path):
    p = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((50, 3)) * 0.05).export(p)
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert "no faces" in _one_line(e)
    q = tmp_path / "empty.obj"
    q.write_text("# nothing\n")
    with pytest.raises(MeshError) as e:
        load_mesh(q)
    _one_line(e)


def test_nan_vertices(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 0.01 0 0\nv nan 0.01 0\nv 0 0 0.01\nf 1 2 3\nf 1 2 4\n")
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert "NaN" in _one_line(e) or "finite" in _one_line(e)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, np.inf, 0]], float) * 0.01
    with pytest.raises(MeshError, match="NaN or infinite"):
        mesh_from_arrays(v, [[0, 1, 2]])


def test_ten_million_faces_refused_before_loading(tmp_path):
    p = tmp_path / "huge.ply"
    # A header declaring 10^7 faces and no body: refusal must not read further.
    p.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 5000000\n"
        b"property float x\nproperty float y\nproperty float z\n"
        b"element face 10000000\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert "10,000,000 faces" in _one_line(e) and "GiB" in _one_line(e)


def test_millimetres_named_with_the_flag(tmp_path):
    p = tmp_path / "mm.stl"
    trimesh.creation.box(extents=(40.0, 50.0, 60.0)).export(p)
    with pytest.raises(MeshError) as e:
        load_mesh(p)
    assert "--mesh-scale" in _one_line(e)
    assert load_mesh(p, scale=0.001).extent.max() == pytest.approx(0.06)


def test_gripper_file_with_negative_width(tmp_path):
    d = GRIPPERS["franka"].to_dict() | {"name": "bad", "max_width": -0.05}
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(MeshError) as e:
        load_gripper(str(p))
    assert "max_width" in _one_line(e)
    t = tmp_path / "ok.toml"
    t.write_text(
        "\n".join(
            f"{k} = {json.dumps(v)}" for k, v in GRIPPERS["franka"].to_dict().items() if k != "name"
        )
    )
    assert load_gripper(str(t)).max_width == GRIPPERS["franka"].max_width
    with pytest.raises(MeshError, match="unknown gripper"):
        load_gripper("robotiq-9000")


def _toml(d: dict) -> str:
    return "\n".join(f"{k} = {json.dumps(v)}" for k, v in d.items())


def test_config_round_trips_through_toml_and_validates():
    cfg = MeshConfig(grid=80, sigma_t=0.004, gripper="franka", closure="nguyen", seed=7)
    back = MeshConfig.from_dict(tomllib.loads(_toml(cfg.to_dict())))
    assert back == cfg
    for bad in (
        {"grid": 8},
        {"sigma_t": -1.0},
        {"closure": "hull"},
        {"mu_mean": float("nan")},
        {"sensor_noise": 0.01, "shape_noise": 0.001},
        {"n_grasps": 0},
    ):
        with pytest.raises(ConfigError):
            MeshConfig(**bad)
    with pytest.raises(ConfigError, match="unknown mesh settings"):
        MeshConfig.from_dict({"grdi": 10})


def test_build_reads_cfg_mesh_or_defaults():
    from mabgrasp.config.resolve import resolve

    from .solids import box

    cfg = resolve(overrides={"mesh": {"grid": 32, "shape_noise": 0.0},
                             "problem": {"n_grasps": 10, "seed": 4}})
    m = build(box(), cfg)
    # [mesh] from the configuration, n_grasps and seed from [problem].
    assert m.config.grid == 32 and m.config.seed == 4 and m.n_arms <= 10
    with pytest.raises(ConfigError, match="MeshConfig or a resolved configuration"):
        build(box(), object())


def test_huge_grid_refused_by_its_memory_estimate():
    from mabgrasp.mesh.sdf import build_sdf

    from .solids import box

    m = box()
    with pytest.raises(ConfigError, match="mesh.grid 1000.*GiB"):
        build_sdf(m.vertices, m.faces, grid=1000)
