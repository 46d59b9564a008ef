"""Brute-force P_F of every grasp on the sample pool."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import ray

from mabgrasp.distributed.actors import WarmActors, acquire_workers, check_warm
from mabgrasp.distributed.placement import worker_bundle
from mabgrasp.distributed.sample_pool import SamplePool
from mabgrasp.distributed.session import connect
from mabgrasp.distributed.settings import resolve_source
from mabgrasp.errors import ConfigError, check_int
from mabgrasp.models.outcomes import BruteForce


@dataclass(frozen=True)
class DistributedBruteForce(BruteForce):
    """:class:`~mabgrasp.models.outcomes.BruteForce` plus how the pool computed it.

    Attributes
    ----------
    extra : dict
        ``wall_s`` (evaluation only), ``ray_startup_s``, ``setup_s``,
        ``workers``, ``batches``, ``samples``, ``worker_compute_s`` (list),
        ``resubmitted_batches``.
    """

    extra: dict = field(default_factory=dict, repr=False)


def brute_force_distributed(problem, n_samples: int, workers: int = 2, seed: int = 0, *,
                            crn: bool = True, start: int = 0, arms=None,
                            address: str | None = None, source=None,
                            target_batch_samples: int = 16384,
                            actor_options: dict | None = None,
                            actors: WarmActors | None = None) -> DistributedBruteForce:
    """Monte-Carlo P_F of every arm from ``n_samples`` pulls each, on the pool.

    Batches are blocks of 32 consecutive pull indices (the sampler's shape-sample
    block, so two workers rarely sample the same shapes) times all the arms, or
    a slice of them of about ``target_batch_samples`` pairs when there are many;
    at most two per worker are in flight. The estimates equal
    ``problem.sampler(seed).brute_force(...)``.

    Parameters
    ----------
    problem : GraspProblem or reward source
    n_samples : int
        Pulls per arm: indices ``start .. start + n_samples - 1``.
    workers : int
    seed : int
    crn, start, arms
        As for :meth:`~mabgrasp.planar.sampler.RewardSampler.brute_force`.
    address : str, optional
    source : reward source, optional
    target_batch_samples : int
    actor_options : dict, optional
        ``{"worker": {...}}`` extra Ray options.
    actors : WarmActors, optional
        Reuse these workers.

    Returns
    -------
    DistributedBruteForce
    """
    n_samples = check_int("n_samples", n_samples, 1)
    workers = check_int("workers", workers, 1)
    start = check_int("start", start, 0)
    target_batch_samples = check_int("target_batch_samples", target_batch_samples, 1)
    src = resolve_source(problem, seed=seed, crn=crn, source=source)
    k = int(src.n_arms)
    arms = np.arange(k, dtype=np.int64) if arms is None else np.asarray(arms, dtype=np.int64)
    if arms.ndim != 1 or arms.size == 0 or arms.min() < 0 or arms.max() >= k:
        raise ConfigError(f"arms must be a non-empty (m,) array of indices in [0, {k})")
    n = n_samples
    block = 32
    # Whole arm ranges per batch when that is at most a few targets: a batch
    # then samples each of its 32 shapes once, where split arm ranges on two
    # workers would sample them twice.
    per_arm_chunk = (arms.size if arms.size * block <= 4 * target_batch_samples
                     else max(1, target_batch_samples // block))
    batches = []
    for j0 in range(0, n, block):
        js = np.arange(j0, min(n, j0 + block), dtype=np.int64) + int(start)
        for a0 in range(0, arms.size, per_arm_chunk):
            batches.append(((j0, a0), arms[a0:a0 + per_arm_chunk], js))
    options = (actor_options or {}).get("worker")
    worker_bundle(options)  # before Ray: bad actor options fail first
    check_warm(actors)
    session = connect(address)
    pool = actors if actors is not None else WarmActors()
    try:
        t0 = time.perf_counter()
        ref = ray.put(src)
        handles, version = acquire_workers(pool, workers, options)
        pool = SamplePool(handles, ref, version, load=True)
        ray.get([h.warmup.remote() for h in handles], timeout=300)
        setup_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        parts = pool.map(batches, grid=True)
        out = np.empty((arms.size, n), dtype=bool)
        for (key, a, js), part in zip(batches, parts, strict=True):
            j0, a0 = key
            out[a0:a0 + a.size, j0:j0 + js.size] = part > 0
        wall = time.perf_counter() - t1
        stats = ray.get([h.stats.remote() for h in handles])
    finally:
        if actors is None:
            pool.close()
        session.shutdown()
    p = out.mean(axis=1)
    return DistributedBruteForce(
        p_f=p, std_err=np.sqrt(p * (1 - p) / n), n_samples=n,
        extra={"wall_s": wall, "ray_startup_s": session.startup_s, "setup_s": setup_s,
               "workers": workers, "batches": len(batches), "samples": int(out.size),
               "worker_compute_s": [float(s["compute_s"]) for s in stats],
               "worker_samples": [int(s["samples"]) for s in stats],
               "resubmitted_batches": pool.stats.resubmitted})
