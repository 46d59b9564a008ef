"""Correlated Thompson against Thompson on the 26 OCRTOC meshes (issue 23).

The issue's target: pulls until the chosen grasp's true P_F is within 3% of
the best, correlated Thompson <= 0.6x Thompson. As the 2D study
(``experiments/correlated.py``): a run is one mesh and one seed (the seed
draws the candidates and every pull); both policies plan ``--horizon`` pulls
on the same live sampler; the "true" P_F of every candidate is estimated from
fresh samples (a block of pull indices no plan touches,
:data:`mabgrasp.experiments.runs.TRUTH_START`): ``--truth-samples`` of every
arm, then the ``--refine-arms`` leaders afresh from ``--refine-samples`` more
(until a refined arm leads, up to 4 rounds). The chosen arm's normalised P_F
(its truth over the best truth) is traced every ``--check-every`` pulls;
"pulls to 3%" is the first checkpoint from which the *mean* curve over the
runs stays >= 0.97 (:func:`mabgrasp.experiments.curves.pulls_to_mean_within`),
with a bootstrap over meshes for its spread, and per run the first checkpoint
from which that run stays within 3%.

``--sweep`` checks the 3D kernel's length scales (centre 0.01 m, axis 0.2 rad,
approach 0.5: :mod:`mabgrasp.bandits.embedding`) on the *tuning* meshes (every
other mesh by name, starting with the first) and reports the default and the
best setting found there on the others (held out).

    nice python experiments/mesh_correlated.py --seeds 3 --sweep --processes 2
    python experiments/mesh_correlated.py --seeds 1 --meshes 3 --horizon 2000   # smoke

Writes ``experiments/out/mesh/mesh_correlated.json`` (and its provenance).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

# This checkout's mabgrasp, not an installed one (experiments/ is sys.path[0]).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from multiprocessing import get_context  # noqa: E402

import numpy as np  # noqa: E402
from paths import OUT, source_numba_cache  # noqa: E402

source_numba_cache()

from mabgrasp.experiments.curves import per_run_within, pulls_to_mean_within  # noqa: E402
from mabgrasp.experiments.output import atomic_write_text  # noqa: E402
from mabgrasp.experiments.runs import TRUTH_START  # noqa: E402

HERE = Path(__file__).resolve().parent
OCRTOC = HERE.parents[1] / "shared" / "data" / "meshes" / "ocrtoc"
#: The embedding's defaults (mabgrasp.bandits.embedding.grasp_embedding).
DEFAULT_SCALES = (0.01, 0.2, 0.5)
#: The sweep: (l_center m, l_axis rad, l_approach).
#: The sweep, one scale at a time around the defaults (l_center m, l_axis rad,
#: l_approach): halved and doubled.
SWEEP = [
    DEFAULT_SCALES,
    (0.005, 0.2, 0.5),
    (0.02, 0.2, 0.5),
    (0.01, 0.1, 0.5),
    (0.01, 0.4, 0.5),
    (0.01, 0.2, 0.25),
    (0.01, 0.2, 1.0),
]


def make_policy_scaled(name: str, scales: tuple[float, float, float], features: tuple):
    """Policy ``name``; for a correlated one with ``scales`` other than the
    defaults, its 3D kernel is that of the embedding at ``scales``
    (``(l_center m, l_axis rad, l_approach)``) of ``features`` (centres, axes,
    approaches), given to it in ``prepare`` in place of the planner's."""
    from mabgrasp.bandits.embedding import grasp_embedding
    from mabgrasp.bandits.registry import make_policy

    pol = make_policy(name)
    if tuple(scales) == DEFAULT_SCALES:
        return pol
    lc, la, lp = scales
    e = grasp_embedding(*features, l_center=lc, l_axis=la, l_approach=lp)
    base = pol.prepare
    pol.prepare = lambda context: base(replace(context, embedding=e))
    return pol


def fresh_pf(sampler, arms: np.ndarray, start: int, n: int, chunk: int = 64) -> np.ndarray:
    """Success fraction of ``arms`` over pulls ``start .. start + n - 1``."""
    total = np.zeros(arms.size)
    for j0 in range(start, start + n, chunk):
        js = np.arange(j0, min(j0 + chunk, start + n), dtype=np.int64)
        r = sampler.pull(np.repeat(arms, js.size), np.tile(js, arms.size))
        total += r.reshape(arms.size, js.size).sum(axis=1)
    return total / n


def truth(sampler, n: int, refine_arms: int, refine_n: int, rounds: int = 4) -> np.ndarray:
    """Fresh-sample P_F of every arm, leaders re-estimated from further samples
    alone (as the 2D study's :func:`~mabgrasp.experiments.runs.ground_truth`)."""
    p = fresh_pf(sampler, np.arange(sampler.n_arms, dtype=np.int64), TRUTH_START, n)
    k = min(refine_arms, p.size)
    ranked = np.argsort(-p, kind="stable")
    refined = np.zeros(p.size, bool)
    for r in range(rounds):
        top = ranked[r * k : (r + 1) * k]
        if top.size == 0:
            break
        p[top] = fresh_pf(sampler, top, TRUTH_START + n, refine_n)
        refined[top] = True
        if refined[int(np.argmax(p))]:
            break
    return p


def run_one(job: dict) -> dict:
    """One mesh and seed: truth, then every (policy, scales) plan's normalised
    P_F curve."""
    from mabgrasp.mesh.config import MeshConfig
    from mabgrasp.mesh.model import build
    from mabgrasp.planning.planner import Planner, build_stopping

    t0 = time.perf_counter()
    model = build(job["mesh"], MeshConfig(n_grasps=job["grasps"], seed=job["seed"]))
    sampler = model.sampler(job["seed"])
    p = truth(sampler, job["truth_samples"], job["refine_arms"], job["refine_samples"])
    t_truth = time.perf_counter() - t0
    f = model.features()
    feat = (f.centers, f.axes, f.approaches)
    grid = np.arange(job["check_every"], job["horizon"] + 1, job["check_every"])
    best = max(float(p.max()), 1e-12)
    curves = {}
    for label, name, scales in job["plans"]:
        pol = make_policy_scaled(name, tuple(scales), feat)
        planner = Planner(
            sampler,
            pol,
            build_stopping(job["horizon"]),
            seed=job["seed"],
            check_every=job["check_every"],
        )
        res = planner.run()
        idx = np.minimum(np.searchsorted(res.trace["pulls"], grid), len(res.trace["pulls"]) - 1)
        curves[label] = (p[np.asarray(res.trace["best"])[idx]] / best).tolist()
    return {
        "mesh": Path(job["mesh"]).stem,
        "seed": job["seed"],
        "arms": model.n_arms,
        "best_pf": float(p.max()),
        "median_pf": float(np.median(p)),
        "curves": curves,
        "seconds": time.perf_counter() - t0,
        "truth_s": t_truth,
    }


def ratio_stats(grid, runs: list[dict], a: str, b: str, boot: int, seed: int = 0) -> dict:
    """Pulls to 3% of the mean curve of ``a`` over that of ``b``, with a
    bootstrap over meshes (all seeds of a mesh resampled together)."""
    meshes = sorted({r["mesh"] for r in runs})
    by_mesh = {m: [r for r in runs if r["mesh"] == m] for m in meshes}

    def ratio(rs):
        ca = np.array([r["curves"][a] for r in rs])
        cb = np.array([r["curves"][b] for r in rs])
        na, nb = pulls_to_mean_within(grid, ca), pulls_to_mean_within(grid, cb)
        return na, nb, (na / nb if math.isfinite(na) and math.isfinite(nb) else math.nan)

    na, nb, r = ratio(runs)
    rng = np.random.default_rng(seed)
    bs = []
    for _ in range(boot):
        pick = rng.choice(len(meshes), len(meshes))
        bs.append(ratio([x for i in pick for x in by_mesh[meshes[i]]])[2])
    bs = np.array(bs)
    ok = bs[np.isfinite(bs)]
    ca = np.array([x["curves"][a] for x in runs])
    cb = np.array([x["curves"][b] for x in runs])
    pa, pb = per_run_within(grid, ca), per_run_within(grid, cb)
    both = np.isfinite(pa) & np.isfinite(pb)
    return {
        "pulls_to_3pct": {a: na, b: nb},
        "ratio": r,
        "ratio_bootstrap_5_50_95": (
            np.percentile(ok, [5, 50, 95]).tolist() if ok.size else [math.nan] * 3
        ),
        "bootstrap_finite": int(ok.size),
        "per_run_median_ratio": (
            float(np.median(pa[both] / np.maximum(pb[both], 1))) if both.any() else math.nan
        ),
        "per_run_reached": {a: int(np.isfinite(pa).sum()), b: int(np.isfinite(pb).sum())},
        "final_norm_pf": {a: float(ca[:, -1].mean()), b: float(cb[:, -1].mean())},
        "runs": len(runs),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--meshes", type=int, default=0, help="first N meshes only (0: all 26)")
    ap.add_argument("--grasps", type=int, default=250)
    ap.add_argument("--horizon", type=int, default=10_000)
    ap.add_argument("--check-every", type=int, default=100)
    ap.add_argument("--truth-samples", type=int, default=600)
    ap.add_argument("--refine-arms", type=int, default=20)
    ap.add_argument("--refine-samples", type=int, default=3000)
    ap.add_argument("--sweep", action="store_true", help="length-scale sweep (tune / held out)")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--bootstrap", type=int, default=2000)
    ap.add_argument("--out", default=str(OUT / "mesh" / "mesh_correlated.json"))
    args = ap.parse_args(argv)
    from mabgrasp.experiments.provenance import output_snapshot, stamp_outputs

    meshes = sorted(OCRTOC.glob("*.ply"))
    if args.meshes:
        meshes = meshes[: args.meshes]
    tune = [m.stem for m in meshes[::2]]
    base = {
        k: getattr(args, k)
        for k in (
            "grasps",
            "horizon",
            "check_every",
            "truth_samples",
            "refine_arms",
            "refine_samples",
        )
    }
    main_plans = [
        ("thompson", "thompson", DEFAULT_SCALES),
        ("thompson-corr", "thompson-corr", DEFAULT_SCALES),
    ]
    jobs = []
    for m in meshes:
        for s in range(args.seeds):
            plans = list(main_plans)
            if args.sweep and s == 0:
                plans += [
                    (f"corr {sc}", "thompson-corr", sc) for sc in SWEEP if sc != DEFAULT_SCALES
                ]
            jobs.append({**base, "mesh": str(m), "seed": s, "plans": plans})
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    runs = []
    with get_context("spawn").Pool(args.processes) as pool:
        for r in pool.imap_unordered(run_one, jobs):
            runs.append(r)
            print(
                f"  {r['mesh']:20s} seed {r['seed']}: K {r['arms']:4d}, best P_F "
                f"{r['best_pf']:.3f}, {r['seconds']:.0f} s",
                flush=True,
            )
    runs.sort(key=lambda r: (r["mesh"], r["seed"]))
    grid = np.arange(args.check_every, args.horizon + 1, args.check_every)
    report = {
        "args": vars(args),
        "tune_meshes": tune,
        "load_average": os.getloadavg(),
        "wall_s": time.perf_counter() - t0,
        "cpu_s_workers": float(sum(r["seconds"] for r in runs)),
        "cpu_s_driver": time.process_time() - cpu0,
    }
    report["main"] = ratio_stats(grid, runs, "thompson-corr", "thompson", args.bootstrap)
    print(
        f"\n== {len(runs)} runs ({len(meshes)} meshes x {args.seeds} seeds), K = "
        f"{args.grasps}, {args.horizon:,} pulls =="
    )
    _print(report["main"])
    if args.sweep:
        first = [r for r in runs if r["seed"] == 0]
        tuning = [r for r in first if r["mesh"] in tune]
        held = [r for r in first if r["mesh"] not in tune]
        table = {}
        for sc in SWEEP:
            label = "thompson-corr" if sc == DEFAULT_SCALES else f"corr {sc}"
            table[str(sc)] = {
                "tune": ratio_stats(grid, tuning, label, "thompson", 0),
                "held_out": ratio_stats(grid, held, label, "thompson", args.bootstrap),
            }
        # The choice: the lowest tuning-mesh ratio (ties: the default).
        score = {k: v["tune"]["ratio"] for k, v in table.items()}
        chosen = min(
            score,
            key=lambda k: (
                score[k] if math.isfinite(score[k]) else math.inf,
                k != str(DEFAULT_SCALES),
            ),
        )
        report["sweep"] = {"table": table, "chosen_on_tuning": chosen}
        print(
            f"\n-- sweep (seed 0): ratio corr / thompson of pulls to 3%, tuning meshes "
            f"({len(tuning)}) | held out ({len(held)}) --"
        )
        for k, v in table.items():
            print(
                f"  {k:22s} tune {v['tune']['ratio']:.3f}   held out "
                f"{v['held_out']['ratio']:.3f} "
                f"[{v['held_out']['ratio_bootstrap_5_50_95'][0]:.2f}, "
                f"{v['held_out']['ratio_bootstrap_5_50_95'][2]:.2f}]"
            )
        print(
            f"  chosen on the tuning meshes: {chosen}; held out: "
            f"{table[chosen]['held_out']['ratio']:.3f} against the default's "
            f"{table[str(DEFAULT_SCALES)]['held_out']['ratio']:.3f}"
        )
    report["runs"] = [{k: v for k, v in r.items() if k != "curves"} for r in runs]
    report["mean_curves"] = {
        label: np.mean([r["curves"][label] for r in runs], axis=0).tolist()
        for label in ("thompson", "thompson-corr")
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    before = output_snapshot(out.parent)
    atomic_write_text(out, json.dumps(report, indent=1, default=float))
    key = json.dumps(
        {k: v for k, v in vars(args).items() if k not in ("processes", "out")}, sort_keys=True
    )
    stamp_outputs(out.parent, "mesh_correlated " + key, before, model="mesh")
    print(
        f"\nwall {report['wall_s']:.0f} s, worker CPU ~{report['cpu_s_workers']:.0f} s; "
        f"load average {os.getloadavg()}; wrote {out}"
    )


def _print(s: dict) -> None:
    a, b = "thompson-corr", "thompson"
    lo, med, hi = s["ratio_bootstrap_5_50_95"]
    print(
        f"  pulls to 3% (mean curve): thompson-corr {s['pulls_to_3pct'][a]:.0f}, thompson "
        f"{s['pulls_to_3pct'][b]:.0f}: ratio {s['ratio']:.3f} (bootstrap over meshes "
        f"5/50/95%: {lo:.2f} / {med:.2f} / {hi:.2f}; target <= 0.6)"
    )
    print(
        f"  per run: median ratio {s['per_run_median_ratio']:.3f}; runs that settle within "
        f"3%: thompson-corr {s['per_run_reached'][a]}, thompson {s['per_run_reached'][b]} "
        f"of {s['runs']}"
    )
    print(
        f"  mean normalised P_F at the horizon: thompson-corr {s['final_norm_pf'][a]:.4f}, "
        f"thompson {s['final_norm_pf'][b]:.4f}"
    )


if __name__ == "__main__":
    main()
