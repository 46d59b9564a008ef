"""The CSR build of :func:`mabgrasp.bandits.similarity.neighbour_lists` (numba).

The arms are bucketed by (x cell, y cell, angle bin) of the scaled embedding
(:func:`buckets`), and one walk over the buckets about an arm's (:func:`_walk`)
serves three jobs: count every row, each pair once, into both its rows
(:func:`count_all`); count sampled rows (:func:`count_rows`, for
``max_neighbors``); and fill each row into its own CSR slice
(:func:`fill_rows`), in arm order within the row's memory, so the writes
stream. Buckets whose bounding box is out of reach are skipped.

The fill examines each pair from both its rows, twice the distance work of a
walk that takes each pair once and writes both ends, but that second write
would land in a random row of the ~``8 nnz``-byte arrays: at K = 100,000
(1.6 GiB) the cache misses cost more than the doubled work. Rows are
independent, so blocks of them are filled by threads (GIL released).

Row order (tested): the arm itself (weight 1), then the neighbours sorted
before it in bucket order, ascending, then those after it in the walk's bucket
order. Row order decides ties in :func:`truncate`.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numba
import numpy as np

#: Cells and bins are 1/_SUB of the reach, scanned +-_SUB: fewer candidates
#: than cells of the whole reach scanned +-1 (25/4 against 9 reach^2 in area).
_SUB = 2


class Buckets(NamedTuple):
    """The cell list of :func:`buckets`: what every walk reads.

    Attributes
    ----------
    es : (K, 4) float64
        The scaled embedding in bucket order.
    key : (K,) int64
        Bucket of each sorted position.
    order : (K,) int64
        Arm at each sorted position.
    start : (nx ny nb + 1,) int64
        First sorted position of each bucket.
    boxes : (n_buckets, 8) or (0, 8) float64
        The buckets' bounding boxes (:func:`_boxes`), or none (no pruning).
    nx, ny, nb : int
        Cells along x and y, angle bins.
    sub : int
        Scan half-width in cells and bins.
    wrap : bool
        Whether angle bins wrap around.
    """

    es: np.ndarray
    key: np.ndarray
    order: np.ndarray
    start: np.ndarray
    boxes: np.ndarray
    nx: int
    ny: int
    nb: int
    sub: int
    wrap: bool


@numba.njit(cache=True)
def _cell_lists(emb, cell, nx, ny, nb, bin_of):
    """Arms sorted by (x cell, y cell, angle bin): keys, order and bucket starts."""
    k = emb.shape[0]
    key = np.empty(k, np.int64)
    x0 = emb[:, 0].min()
    y0 = emb[:, 1].min()
    for i in range(k):
        cx = min(int((emb[i, 0] - x0) / cell), nx - 1)
        cy = min(int((emb[i, 1] - y0) / cell), ny - 1)
        key[i] = (cx * ny + cy) * nb + bin_of[i]
    order = np.argsort(key, kind="mergesort")
    start = np.zeros(nx * ny * nb + 1, np.int64)
    for i in range(k):
        start[key[i] + 1] += 1
    for b in range(nx * ny * nb):
        start[b + 1] += start[b]
    return key, order, start


@numba.njit(cache=True)
def _boxes(es, key, n_buckets):
    """Per bucket, the bounding box of its members: (n_buckets, 8), the four
    lower then the four upper bounds (empty buckets: +inf, -inf)."""
    out = np.empty((n_buckets, 8))
    out[:, :4] = np.inf
    out[:, 4:] = -np.inf
    for p in range(es.shape[0]):
        b = key[p]
        for q in range(4):
            out[b, q] = min(out[b, q], es[p, q])
            out[b, 4 + q] = max(out[b, 4 + q], es[p, q])
    return out


def buckets(cfg, x, emb: np.ndarray, r: float) -> Buckets:
    """The cell list at reach ``r``.

    Parameters
    ----------
    cfg : KernelConfig
    x : GraspFeatures
    emb : (K, 4) float64
        The scaled embedding (``kernel._embed``).
    r : float
        Reach in embedding units.

    Returns
    -------
    Buckets
        Boxes are left out ((0, 8)) when there are over ``4 K + 1024``
        buckets, to bound the memory.
    """
    k = x.n_arms
    sub = _SUB
    cell = r / sub
    nx = max(1, min(int(np.ptp(emb[:, 0]) / cell) + 1, 4096))
    ny = max(1, min(int(np.ptp(emb[:, 1]) / cell) + 1, 4096))
    if cfg.periodic and cfg.angle_scale * r < 1.0:
        # |sin(dpsi)| <= l_psi r: dpsi within asin(l_psi r) of 0 or pi.
        width = math.asin(cfg.angle_scale * r)
        nb = max(1, min(int(sub * math.pi / width), 256))
        phase = np.mod(x.angles, math.pi)
        bin_of = np.minimum((phase / math.pi * nb).astype(np.int64), nb - 1)
        wrap = True
    elif not cfg.periodic:
        width = cfg.angle_scale * r
        lo = float(x.angles.min())
        nb = max(1, min(int(sub * float(np.ptp(x.angles)) / width) + 1, 4096))
        bin_of = np.minimum(((x.angles - lo) / (width / sub)).astype(np.int64), nb - 1)
        wrap = False
    else:
        nb, bin_of, wrap = 1, np.zeros(k, np.int64), True
    if nb <= 2 * sub:
        nb, bin_of = 1, np.zeros(k, np.int64)
    key, order, start = _cell_lists(emb, cell, nx, ny, nb, bin_of)
    es = np.ascontiguousarray(emb[order])
    key_s = np.ascontiguousarray(key[order])
    n_buckets = nx * ny * nb
    boxes = _boxes(es, key_s, n_buckets) if n_buckets <= 4 * k + 1024 else np.empty((0, 8))
    return Buckets(es, key_s, order, start, boxes, nx, ny, nb, sub, wrap)


#: Modes of :func:`_walk`: count a row; fill it; count the pairs after the
#: arm into both ends (each pair once).
_COUNT, _FILL, _BOTH = 0, 1, 2


@numba.njit(inline="always", cache=True)
def _pairs(es, r2, p, t0, t1, n, mode, idx, d2s, order, both):
    """Sorted positions ``t0 <= t < t1`` within reach of ``p``: counted (and
    for ``_BOTH`` also added to ``both[t]``), or for ``_FILL`` written as the
    row's entries ``n, n + 1, ...`` (``idx`` the arm, ``d2s`` the squared
    distance). Returns the row's next ``n``.

    The loops are branch-free: the counts vectorise, and the fill writes every
    candidate at the row's next slot and advances past the ones in reach (a
    branch there would mispredict on about every other candidate); the guard
    keeps the writes inside the row (``idx``, ``d2s`` are its slices).
    """
    if mode == _FILL:
        cap = idx.shape[0]
        for t in range(t0, t1):
            d2 = 0.0
            for q in range(4):
                d = es[p, q] - es[t, q]
                d2 += d * d
            if n < cap:
                idx[n] = order[t]
                d2s[n] = d2
            n += d2 <= r2
        return n
    c = 0
    if mode == _BOTH:
        for t in range(t0, t1):
            d2 = 0.0
            for q in range(4):
                d = es[p, q] - es[t, q]
                d2 += d * d
            hit = d2 <= r2
            both[t] += hit
            c += hit
        return n + c
    for t in range(t0, t1):
        d2 = 0.0
        for q in range(4):
            d = es[p, q] - es[t, q]
            d2 += d * d
        c += d2 <= r2
    return n + c


@numba.njit(inline="always", cache=True)
def _far(es, r2, p, boxes, bucket):
    """True when no member of ``bucket`` can be within reach of ``p``: its box
    is not. The box's gaps are at most the members' differences and summed in
    the same order, so this never drops a pair that :func:`_pairs` keeps."""
    if boxes.shape[0] == 0:
        return False
    g2 = 0.0
    for q in range(4):
        x = es[p, q]
        g = max(boxes[bucket, q] - x, x - boxes[bucket, 4 + q], 0.0)
        g2 += g * g
    return g2 > r2


@numba.njit(cache=True)
def _walk(g, r2, p, mode, idx, d2s, both):
    """The neighbours of sorted position ``p`` (in the cell list ``g``, a
    :class:`Buckets`) other than itself, as
    :func:`_pairs` takes them in ``mode`` (``_BOTH``: only those after ``p``).
    Returns their count.

    First those sorted before ``p``, in sorted order (buckets of ascending id),
    then those after it, buckets in the (x, y, bin offset) order of the scan;
    buckets whose bounding box is out of reach are skipped (~30% of the
    candidate pairs at K = 100,000).
    """
    es, key, order, start, boxes = g.es, g.key, g.order, g.start, g.boxes
    nx, ny, nb, sub, wrap = g.nx, g.ny, g.nb, g.sub, g.wrap
    b = key[p]
    ab = b % nb
    cy = (b // nb) % ny
    cx = b // (nb * ny)
    span = sub if nb > 1 else 0
    n = 0
    for gx in range(max(cx - sub, 0), min(cx + sub + 1, nx)):
        for gy in range(max(cy - sub, 0), min(cy + sub + 1, ny)):
            base = (gx * ny + gy) * nb
            if base > b or mode == _BOTH:
                break
            # Bins in ascending order: the offsets wrapped past nb - 1 (now
            # lowest), those in range, those wrapped below 0 (now highest);
            # nb > 2 sub, so the bins are distinct and these runs ascend.
            for phase in range(3):
                if phase == 1:
                    lo_db, hi_db, shift = max(-span, -ab), min(span, nb - 1 - ab), 0
                elif not wrap:
                    continue
                elif phase == 0:
                    lo_db, hi_db, shift = max(-span, nb - ab), span, -nb
                else:
                    lo_db, hi_db, shift = -span, min(span, -ab - 1), nb
                for db in range(lo_db, hi_db + 1):
                    bucket = base + ab + db + shift
                    if bucket > b:
                        continue
                    t0, t1 = start[bucket], p if bucket == b else start[bucket + 1]
                    # Empty buckets first: at small K most are.
                    if t0 < t1 and not _far(es, r2, p, boxes, bucket):
                        n = _pairs(es, r2, p, t0, t1, n, mode, idx, d2s, order, both)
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
                t0, t1 = p + 1 if bucket == b else start[bucket], start[bucket + 1]
                if t0 < t1 and not _far(es, r2, p, boxes, bucket):
                    n = _pairs(es, r2, p, t0, t1, n, mode, idx, d2s, order, both)
    return n


@numba.njit(cache=True)
def count_rows(g, r2, rows):
    """Row lengths (the arm itself included) of the sorted positions ``rows``
    of the cell list ``g``.

    Returns
    -------
    (len(rows),) int64
    """
    out = np.empty(rows.shape[0], np.int64)
    no_i, no_d, no_o = np.empty(0, np.int32), np.empty(0), np.empty(0, np.int64)
    for q in range(rows.shape[0]):
        out[q] = 1 + _walk(g, r2, rows[q], _COUNT, no_i, no_d, no_o)
    return out


@numba.njit(cache=True)
def count_all(g, r2):
    """Every row's length (the arm itself included), by sorted position: (K,)
    int64. Each pair is examined once and counted into both its rows, half the
    work of :func:`count_rows` on every row, with writes to a (K,) array that
    stays in cache (serial: the other end is another row's count)."""
    k = g.es.shape[0]
    both = np.ones(k, np.int64)
    no_i, no_d = np.empty(0, np.int32), np.empty(0)
    for p in range(k):
        both[p] += _walk(g, r2, p, _BOTH, no_i, no_d, both)
    return both


@numba.njit(cache=True)
def _alloc(nnz):
    # Allocated by numba, not numpy: numpy asks for transparent huge pages on
    # large arrays, and the compaction that can set off costs several times
    # the plain page faults for the 1.6 GiB at K = 100,000.
    return np.empty(nnz, np.int32), np.empty(nnz, np.float32)


@numba.njit(cache=True, nogil=True)
def _fill_block(g, r2, indptr, idx, weights, p0, p1):
    """Fill the rows of sorted positions ``p0 <= p < p1`` (GIL released)."""
    for p in range(p0, p1):
        i = g.order[p]
        lo, hi = indptr[i], indptr[i + 1]
        idx[lo] = i
        weights[lo] = 1.0
        d2s = np.empty(hi - lo - 1)
        _walk(g, r2, p, _FILL, idx[lo + 1 : hi], d2s, g.order)
        # The weights of the entries kept only: exp is the costliest step.
        for q in range(hi - lo - 1):
            weights[lo + 1 + q] = math.exp(-0.5 * d2s[q])


def fill_rows(grid: Buckets, r2: float, indptr: np.ndarray, workers: int | None = None) -> tuple:
    """The CSR rows of every arm.

    Blocks of rows go to ``workers`` threads as each thread comes free, so a
    thread stalled by other work on a shared machine holds up one block, not a
    fixed half of the rows: numba's ``prange`` splits the rows evenly up
    front, and under load that can make two threads slower than one. Rows
    are independent, so the lists do not depend on the split.

    Parameters
    ----------
    grid : Buckets
        From :func:`buckets`.
    r2 : float
        Squared reach.
    indptr : (K + 1,) int64
        Row pointers, from :func:`count_all`.
    workers : int, optional
        Threads; by default one below 10^6 entries, else the CPUs this
        process may use.

    Returns
    -------
    indices : (nnz,) int32
    weights : (nnz,) float32
        ``k(i, j)`` rounded to float32 (the arm itself first, weight 1).
    """
    idx, weights = _alloc(int(indptr[-1]))
    k = grid.order.shape[0]
    step = max(256, -(-k // 64))
    blocks = [(p0, min(p0 + step, k)) for p0 in range(0, k, step)]
    if workers is None:
        # Small builds stay on this thread: a pool costs ~1 ms to start.
        workers = (
            1
            if idx.shape[0] < 1_000_000
            else (
                len(os.sched_getaffinity(0))
                if hasattr(os, "sched_getaffinity")
                else os.cpu_count() or 1
            )
        )

    def run(block):
        _fill_block(grid, r2, indptr, idx, weights, block[0], block[1])

    if workers <= 1 or len(blocks) == 1:
        for block in blocks:
            run(block)
    else:
        with ThreadPoolExecutor(min(workers, len(blocks))) as pool:
            list(pool.map(run, blocks))
    return idx, weights


@numba.njit(cache=True)
def truncate(indptr, indices, weights, m):
    """Keep the ``m`` largest weights of each row (the arm itself stays first)."""
    k = indptr.shape[0] - 1
    new_ptr = np.zeros(k + 1, np.int64)
    for i in range(k):
        new_ptr[i + 1] = new_ptr[i] + min(m, indptr[i + 1] - indptr[i])
    out_i = np.empty(new_ptr[k], np.int32)
    out_w = np.empty(new_ptr[k], np.float32)
    for i in range(k):
        lo, hi = indptr[i], indptr[i + 1]
        keep = new_ptr[i + 1] - new_ptr[i]
        out_i[new_ptr[i]] = indices[lo]
        out_w[new_ptr[i]] = weights[lo]
        if keep == hi - lo:
            out_i[new_ptr[i] : new_ptr[i + 1]] = indices[lo:hi]
            out_w[new_ptr[i] : new_ptr[i + 1]] = weights[lo:hi]
        elif keep > 1:
            # The (keep - 1)-th largest weight, in O(row), then the entries
            # above it and as many equal to it as fit, in row order.
            cut = -np.partition(-weights[lo + 1 : hi], keep - 2)[keep - 2]
            above = 0
            for t in range(lo + 1, hi):
                above += weights[t] > cut
            ties = keep - 1 - above
            p = new_ptr[i] + 1
            for t in range(lo + 1, hi):
                w = weights[t]
                if w > cut or (w == cut and ties > 0):
                    if w == cut:
                        ties -= 1
                    out_i[p] = indices[t]
                    out_w[p] = w
                    p += 1
    return new_ptr, out_i, out_w
