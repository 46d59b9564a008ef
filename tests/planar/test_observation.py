"""The observation models: the dense one (paper's text) and the code's quadtree one."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from mabgrasp.config.presets import get_protocol
from mabgrasp.errors import ConfigError
from mabgrasp.planar.observation import ObservationConfig, observe, quadtree_centers
from mabgrasp.planar.shapes import builtin_shape, load_shape

QUAD = ObservationConfig(model="quadtree")


def test_quadtree_centers_of_a_uniform_and_a_one_pixel_mask():
    # A uniform 8 x 8 mask is one block, centre at (4, 4).
    assert quadtree_centers(np.ones((8, 8), bool), 1).tolist() == [[4, 4]]
    # One foreground pixel in a corner: 3 blocks of 4, 3 of 2 and 4 of 1.
    mask = np.ones((8, 8), bool)
    mask[0, 0] = False
    c = quadtree_centers(mask, 1)
    assert len(c) == 10
    # Centres are top-left + side // 2: (6, 6), (6, 2), (2, 6) for the 4-blocks, ...
    assert {tuple(x) for x in c.tolist()} == {(6, 6), (6, 2), (2, 6), (3, 3), (3, 1), (1, 3),
                                              (1, 1), (1, 0), (0, 1), (0, 0)}
    # With blocks of at least 2 the 2 x 2 corner block is not split.
    assert len(quadtree_centers(mask, 2)) == 7


def test_quadtree_values_are_the_exact_sdf_and_noise_is_only_a_variance():
    shape = builtin_shape("fish")
    obs = observe(shape, QUAD, np.random.default_rng(3))
    # Independent bilinear interpolation of the true SDF at the points.
    exact = ndimage.map_coordinates(shape.sdf, [obs.points[:, 1], obs.points[:, 0]], order=1,
                                    mode="nearest")
    inside_grid = (obs.points >= 0).all(axis=1)
    np.testing.assert_allclose(obs.values[inside_grid], exact[inside_grid], atol=1e-9)
    # Variances: near-surface ones in [0, surface_var], every other one far_var.
    assert (obs.point_var >= 0).all() and (obs.point_var <= QUAD.surface_var).all()
    far = np.abs(obs.values) > 2.0
    assert far.any() and np.all(obs.point_var[far] == QUAD.far_var)
    assert (obs.point_var < QUAD.far_var).sum() > 10


def _classes(obs, cfg):
    """Observed interior and near-surface point counts (near-surface points have
    variance ``surface_var * U(0, 1) < far_var`` almost surely)."""
    interior = obs.values < cfg.interior_level
    return int(interior.sum()), int((~interior & (obs.point_var < cfg.far_var)).sum())


def test_sparse_interior_and_near_surface_fractions():
    # The candidate points depend on the shape only; the dropping on the stream.
    shape = builtin_shape("ellipse")
    everything = ObservationConfig(model="quadtree", interior_keep=1.0, surface_drop=0.0)
    n_int, n_surf = _classes(observe(shape, everything, np.random.default_rng(0)), everything)
    assert n_int > 20 and n_surf > 20
    runs = 200
    kept = np.array([_classes(observe(shape, QUAD, np.random.default_rng(100 + s)), QUAD)
                     for s in range(runs)]).sum(axis=0)
    # Binomial rates, 4 standard errors.
    for got, n, p in ((kept[0], n_int, QUAD.interior_keep),
                      (kept[1], n_surf, 1.0 - QUAD.surface_drop)):
        rate = got / (runs * n)
        se = np.sqrt(p * (1 - p) / (runs * n))
        assert abs(rate - p) < 4 * se, (rate, p, se)


def test_block_occlusion_observes_nothing_near_the_shape_inside_the_block(kimia_dir):
    cfg = get_protocol("original").observation
    assert cfg.block == (12.0, 38.5)
    lo, hi = cfg.block
    for name in ("trainimage1_1", "trainimage6_5"):
        shape = load_shape(kimia_dir / f"{name}.png")
        obs = observe(shape, cfg, np.random.default_rng(0))
        in_block = ((obs.points >= lo) & (obs.points <= hi)).all(axis=1)
        # Only points away from the object survive in the block (the code
        # removed near-surface and interior ones, kept the far background).
        assert in_block.any()
        assert (obs.values[in_block] >= cfg.surface_band).all()
        assert not obs.occupancy[13:39, 13:39][shape.sdf[13:39, 13:39] < 0].any()
        # Without the block, points on and in the object are observed there.
        free = observe(shape, ObservationConfig(model="quadtree"), np.random.default_rng(0))
        in_free = ((free.points >= lo) & (free.points <= hi)).all(axis=1)
        assert (free.values[in_free] < cfg.surface_band).sum() > 10


def test_dense_model_is_unchanged_by_default():
    shape = builtin_shape("fish")
    a = observe(shape, ObservationConfig(), np.random.default_rng(1))
    assert a.points is None
    assert 0.6 < a.occupancy.mean() < 0.95


@pytest.mark.parametrize("kwargs", [
    {"model": "sparse"}, {"surface_drop": 1.5}, {"interior_keep": -0.1}, {"block": (3.0,)},
    {"block": (20.0, 10.0)}, {"upsample": 0}, {"far_var": -1.0}, {"surface_var": "x"},
])
def test_bad_observation_config(kwargs):
    with pytest.raises(ConfigError):
        ObservationConfig(**kwargs)
