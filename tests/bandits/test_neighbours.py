"""The CSR build of the neighbour lists (``mabgrasp.bandits._neighbours``): the
rows of the former pair-once walk, entry for entry, whatever the threads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mabgrasp.bandits import _neighbours as nbr
from mabgrasp.bandits.similarity import GraspFeatures, KernelConfig, _embed, neighbour_lists


def _candidates(problem, k: int, seed: int) -> GraspFeatures:
    """``k`` candidate grasps of a real shape (the benchmark's kind of features)."""
    from mabgrasp.planar.grasps import sample_candidates

    cand = sample_candidates(problem.gpis.mean, k, np.random.default_rng(seed))
    return GraspFeatures(cand.centers, cand.angles)


def _pair_once_rows(grid, r2):
    """The former build, in Python: each pair of buckets, and of arms, taken once
    from the earlier arm in bucket order, both ends appended as it goes."""
    es, key, order, start, _, nx, ny, nb, sub, wrap = grid
    rows = [[(i, 1.0)] for i in range(len(order))]  # by arm, the arm itself first
    span = sub if nb > 1 else 0
    for s in range(len(order)):
        b = int(key[s])
        ab, cy, cx = b % nb, (b // nb) % ny, b // (nb * ny)
        for gx in range(max(cx - sub, 0), min(cx + sub + 1, nx)):
            for gy in range(max(cy - sub, 0), min(cy + sub + 1, ny)):
                for db in range(-span, span + 1):
                    gb = ab + db
                    if wrap:
                        gb %= nb
                    elif gb < 0 or gb >= nb:
                        continue
                    bucket = (gx * ny + gy) * nb + gb
                    if bucket < b:
                        continue
                    t0 = s + 1 if bucket == b else int(start[bucket])
                    for t in range(t0, int(start[bucket + 1])):
                        d2 = 0.0
                        for c in range(4):
                            d = es[s, c] - es[t, c]
                            d2 += d * d
                        if d2 <= r2:
                            w = float(np.float32(math.exp(-0.5 * d2)))
                            rows[order[s]].append((int(order[t]), w))
                            rows[order[t]].append((int(order[s]), w))
    return rows


def _build(cfg, x, workers=None, boxes=True):
    emb = _embed(cfg, x)
    r = cfg.radius
    grid = nbr.buckets(cfg, x, emb, r)
    if not boxes:
        grid = grid._replace(boxes=np.empty((0, 8)))
    counts = np.empty(x.n_arms, np.int64)
    counts[grid.order] = nbr.count_all(grid, r * r)
    indptr = np.zeros(x.n_arms + 1, np.int64)
    np.cumsum(counts, out=indptr[1:])
    idx, w = nbr.fill_rows(grid, r * r, indptr, workers=workers)
    return grid, indptr, idx, w


@pytest.mark.parametrize("cfg", [KernelConfig(), KernelConfig(center_scale=0.7, angle_scale=0.05),
                                 KernelConfig(tol=0.01, periodic=False),
                                 KernelConfig(center_scale=4.0, angle_scale=0.6)])
def test_rows_are_the_pair_once_walks_entry_for_entry(cfg, fish_problem):
    x = _candidates(fish_problem, 400, seed=2)
    grid, indptr, idx, w = _build(cfg, x)
    ref = _pair_once_rows(grid, cfg.radius ** 2)
    assert np.diff(indptr).tolist() == [len(row) for row in ref]
    assert idx.tolist() == [i for row in ref for i, _ in row]
    assert w.tolist() == [v for row in ref for _, v in row]


def test_counts_and_rows_do_not_depend_on_threads_or_box_pruning(fish_problem):
    cfg = KernelConfig(center_scale=2.5, angle_scale=0.3)
    x = _candidates(fish_problem, 3000, seed=5)
    grid, indptr, idx, w = _build(cfg, x, workers=1)
    order = grid.order
    assert grid.boxes.shape[0] == grid.nx * grid.ny * grid.nb  # the pruning is on
    one_sided = nbr.count_rows(grid, cfg.radius ** 2, np.arange(3000, dtype=np.int64))
    np.testing.assert_array_equal(np.diff(indptr)[order], one_sided)
    # 3000 rows are 12 blocks of 256 for the threads.
    for workers, boxes in ((3, True), (1, False)):
        _, indptr2, idx2, w2 = _build(cfg, x, workers=workers, boxes=boxes)
        np.testing.assert_array_equal(indptr2, indptr)
        np.testing.assert_array_equal(idx2, idx)
        np.testing.assert_array_equal(w2, w)


def test_public_build_is_the_staged_build(fish_problem):
    cfg = KernelConfig()
    x = _candidates(fish_problem, 1500, seed=7)
    _, indptr, idx, w = _build(cfg, x)
    lists = neighbour_lists(cfg, x)
    np.testing.assert_array_equal(lists.indptr, indptr)
    np.testing.assert_array_equal(lists.indices, idx)
    np.testing.assert_array_equal(lists.weights, w)
    assert lists.nbytes == 8 * 1501 + 8 * idx.size
