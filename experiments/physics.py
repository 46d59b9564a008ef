"""Issue 24's physics check: P_F against simulated lift-and-shake success.

    python experiments/physics.py [--dataset DIR] [--objects 20] [--noise 1 2]
                                  [--workers 2] [--quick] [--out DIR]
    python experiments/physics.py --mesh [--dataset DIR] ...     # the 3D part

For each of ``--objects`` Kimia-99 shapes (every ``99 / objects``-th file, so
every class appears) and each noise factor (1: the stated protocol; 2: every
standard deviation doubled), :func:`mabgrasp.physics.experiment.object_study`
picks 20 candidates spread over P_F (10 trials each) and the picks
(Thompson after 10,000 pulls, Dex-Net's rule, nominal, best Ferrari-Canny,
and 5 random candidates pooled; 20 trials each). Writes ``physics.json`` (every trial) and
``physics_pf_vs_success.png`` / ``physics_picks.png`` under ``--out``
(default ``experiments/out/physics``) and prints the figures of the README's
"Physics check" section.

With ``--mesh`` it runs the 3D part instead, on every mesh of ``--dataset``
(default the 26 OCRTOC meshes), by
:func:`mabgrasp.physics.mesh_experiment.mesh_object_study`, into
``physics_mesh.json`` and ``physics_mesh_*.png``; ``--mesh
--add-ferrari-canny`` adds the Ferrari-Canny pick to a run made without it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from multiprocessing import get_context
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from paths import KIMIA99, OCRTOC, source_numba_cache  # noqa: E402

source_numba_cache()


def _study(args: tuple) -> dict:
    from threadpoolctl import threadpool_limits

    from mabgrasp.physics.experiment import object_study
    from mabgrasp.physics.mesh_experiment import mesh_object_study

    spec, noise, kw = args
    study = mesh_object_study if kw.pop("mesh", False) else object_study
    # One BLAS thread per worker: objects fill the cores, and a GPIS fit's
    # answer must not depend on the thread count (mabgrasp.dataset).
    with threadpool_limits(1):
        return study(spec, noise=noise, **kw)


def _fc_row(args: tuple) -> dict:
    from threadpoolctl import threadpool_limits

    from mabgrasp.physics.mesh_experiment import ferrari_canny_pick

    spec, noise, seed = args
    with threadpool_limits(1):
        return ferrari_canny_pick(spec, noise, seed=seed)


def _add_ferrari_canny(out: Path, workers: int) -> int:
    """Add the 3D Ferrari-Canny pick's trials to ``out/physics_mesh.json`` (a
    run made before the pick existed; the other rows do not depend on it)."""
    from mabgrasp.experiments.provenance import output_snapshot, stale_outputs, stamp_outputs

    name = "physics_mesh.json"
    if name in stale_outputs(out):
        raise SystemExit(f"{out / name} was made by another results version: run it again")
    before = output_snapshot(out)
    doc = json.loads((out / name).read_text())
    tasks = [(r["shape"], r["noise"], 0) for r in doc["records"]]
    t0 = time.perf_counter()
    with get_context("spawn").Pool(workers) as pool:
        for rec, row in zip(doc["records"], pool.imap(_fc_row, tasks), strict=True):
            rec["picks"]["ferrari_canny"] = row
            rec["seconds"]["trials"] += row["trials"]
    doc["ferrari_canny_wall_s"] = time.perf_counter() - t0
    (out / name).write_text(json.dumps(doc, indent=1))
    rc = _report(out, name)
    key = json.dumps({"study": name, "added": "ferrari_canny", "tasks": tasks}, sort_keys=True)
    stamp_outputs(out, key, before, model="mesh")
    return rc


def _plots(records: list[dict], out: Path, tag: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mabgrasp.physics.experiment import PICKS, analyse

    noises = sorted({r["noise"] for r in records})
    fig, axes = plt.subplots(1, len(noises), figsize=(5 * len(noises), 4.2), squeeze=False)
    for ax, nz in zip(axes[0], noises, strict=True):
        rec = [r for r in records if r["noise"] == nz]
        p = [s["p_f"] for r in rec for s in r["spread"]]
        y = [s["successes"] / s["trials"] for r in rec for s in r["spread"]]
        jitter = np.random.default_rng(0).uniform(-0.015, 0.015, len(y))
        ax.scatter(p, np.array(y) + jitter, s=9, alpha=0.5)
        a = analyse(rec)
        ax.set_title(f"noise x{nz:g}: Spearman {a['spearman']:.2f}, AUC {a['auc']:.2f}")
        ax.set_xlabel("P_F (model, 1000 samples)")
        ax.set_ylabel("simulated success rate (10 trials)")
        ax.set_ylim(-0.05, 1.05)
    fig.tight_layout()
    fig.savefig(out / f"physics{tag}_pf_vs_success.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    width = 0.8 / len(noises)
    names = [k for k in PICKS if all(k in r["picks"] for r in records)]
    for i, nz in enumerate(noises):
        a = analyse([r for r in records if r["noise"] == nz])["picks"]
        vals = [a[k]["success"] for k in names]
        ax.bar(np.arange(len(names)) + i * width, vals, width, label=f"noise x{nz:g}")
    ax.set_xticks(np.arange(len(names)) + width * (len(noises) - 1) / 2, names)
    ax.set_ylabel("mean simulated success")
    ax.set_ylim(0, 1)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"physics{tag}_picks.png", dpi=110)
    plt.close(fig)


def _friction(out: Path) -> int:
    """Success of Thompson's top grasps (noise x1) by the trials' drawn friction."""
    import numpy as np

    from mabgrasp.physics.config import TrialConfig
    from mabgrasp.physics.simulate import TRIAL_START, trial_poses
    from mabgrasp.planning.planner import as_problem

    doc = json.loads((out / "physics.json").read_text())
    mus, held = [], []
    for r in doc["records"]:
        if r["noise"] != 1.0:
            continue
        t = r["picks"]["thompson"]
        problem = as_problem(r["shape"], n_grasps=1000, seed=0)
        poses = trial_poses(problem, t["arm"], t["trials"], 0, TrialConfig(), TRIAL_START)
        mus += [p.mu for p in poses]
        held += t["outcomes"]
    mu, ok = np.array(mus), np.array(held, dtype=bool)
    for lo, hi in ((0.0, 0.1), (0.1, 0.2), (0.2, 0.35), (0.35, 0.6), (0.6, np.inf)):
        s = (mu >= lo) & (mu < hi)
        print(f"mu in [{lo:g}, {hi:g}): {s.sum():3d} trials, held {ok[s].mean():.2f}")
    low = mu < 0.2
    print(
        f"failures with mu < 0.2: {(~ok & low).sum()} of {(~ok).sum()}; "
        f"{100 * low.mean():.0f}% of the draws have mu < 0.2"
    )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default=None, help="Kimia-99 PNGs (or with --mesh, meshes)")
    ap.add_argument(
        "--mesh", action="store_true", help="the 3D part: every mesh of --dataset (OCRTOC)"
    )
    ap.add_argument("--objects", type=int, default=20)
    ap.add_argument("--noise", type=float, nargs="+", default=[1.0, 2.0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="3 objects, 8 candidates, 5 trials")
    ap.add_argument("--out", default=str(HERE / "out" / "physics"))
    ap.add_argument(
        "--analyse-only",
        action="store_true",
        help="re-summarise --out's physics.json and redraw, without trials",
    )
    ap.add_argument(
        "--add-ferrari-canny",
        action="store_true",
        help="with --mesh: add the Ferrari-Canny pick to --out's physics_mesh.json",
    )
    ap.add_argument(
        "--friction",
        action="store_true",
        help="Thompson's trials at noise x1 by their drawn pad friction (from "
        "--out's physics.json; rebuilds the problems, no trials)",
    )
    args = ap.parse_args(argv)
    name = "physics_mesh.json" if args.mesh else "physics.json"
    if args.friction:
        return _friction(Path(args.out))
    if args.analyse_only:
        return _report(Path(args.out), name)
    if args.add_ferrari_canny:
        return _add_ferrari_canny(Path(args.out), args.workers)

    from mabgrasp.physics.engine import engine_version

    kw = {"seed": args.seed}
    if args.mesh:
        files = sorted(
            p
            for p in Path(args.dataset or OCRTOC).iterdir()
            if p.suffix.lower() in (".ply", ".obj", ".stl", ".off")
        )
        specs = [str(f) for f in files[: 3 if args.quick else None]]
        kw["mesh"] = True
    else:
        from mabgrasp.planar.shapes import dataset_files

        files = dataset_files(args.dataset or KIMIA99)
        n_obj = 3 if args.quick else args.objects
        step = max(1, len(files) // n_obj)
        specs = [str(f) for f in files[::step][:n_obj]]
    if args.quick:
        kw.update(spread=8, trials=5, baseline_trials=5, pulls=2000)
    tasks = [(s, nz, dict(kw)) for nz in args.noise for s in specs]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from mabgrasp.experiments.provenance import output_snapshot, stamp_outputs

    before = output_snapshot(out)
    t0 = time.perf_counter()
    records = []
    with get_context("spawn").Pool(args.workers) as pool:
        for i, rec in enumerate(pool.imap(_study, tasks), 1):
            records.append(rec)
            busy = sum(rec["seconds"][k] for k in ("screen", "plan", "refine", "simulate"))
            print(
                f"[{i}/{len(tasks)}] {Path(rec['shape']).stem} noise x{rec['noise']:g}: "
                f"{rec['pieces']} pieces, thompson {rec['picks']['thompson']['successes']}"
                f"/{rec['picks']['thompson']['trials']}, "
                f"{busy:.0f} s",
                flush=True,
            )
    wall = time.perf_counter() - t0
    n_trials = sum(r["seconds"]["trials"] for r in records)
    sim_s = sum(r["seconds"]["simulate"] for r in records)
    doc = {
        "engine": engine_version(),
        "wall_s": wall,
        "workers": args.workers,
        "cpus": os.cpu_count(),
        "trials": n_trials,
        "simulate_s": sim_s,
        "noise": args.noise,
        "records": records,
    }
    (out / name).write_text(json.dumps(doc, indent=1))
    rc = _report(out, name)
    # Provenance of what this run wrote: results version and the study's settings.
    key = json.dumps({"study": name, "kw": kw, "noise": args.noise, "specs": specs}, sort_keys=True)
    stamp_outputs(out, key, before, model="mesh" if args.mesh else "planar")
    return rc


def _report(out: Path, name: str = "physics.json") -> int:
    """Summarise ``out/NAME`` (into it too), draw the plots, print the figures."""
    from mabgrasp.physics.experiment import PICKS, analyse

    doc = json.loads((out / name).read_text())
    records = doc["records"]
    noises = sorted({r["noise"] for r in records})
    summary = {nz: analyse([r for r in records if r["noise"] == nz]) for nz in noises}
    doc["summary"] = {f"{k:g}": v for k, v in summary.items()}
    (out / name).write_text(json.dumps(doc, indent=1))
    _plots(records, out, "_mesh" if name == "physics_mesh.json" else "")
    n_objects = len({r["shape"] for r in records})
    # Counted from the trials themselves (a record's own count can be stale).
    n_trials = sum(s["trials"] for r in records for s in [*r["spread"], *r["picks"].values()])
    doc["trials"] = n_trials
    sim_s, wall = doc["simulate_s"], doc["wall_s"]
    print(
        f"\n{n_objects} objects x {len(noises)} noise levels, {n_trials} trials, "
        f"{wall / 60:.1f} min wall on {doc['workers']} workers ({doc['cpus']} cores); "
        f"{sim_s / n_trials:.3f} s wall per trial (scene build included)"
    )
    for nz, a in summary.items():
        so = a.get("spearman_objects", {})
        print(
            f"noise x{nz:g}: Spearman {a['spearman']:.3f} pooled over {a['candidates']} "
            f"candidates (per object median {so.get('median', float('nan')):.2f}, "
            f"IQR {so.get('q25', float('nan')):.2f}..{so.get('q75', float('nan')):.2f}), "
            f"AUC {a['auc']:.3f}, trial success {a['trial_success']:.3f}"
        )
        for k in PICKS:
            if k not in a["picks"]:
                continue
            p = a["picks"][k]
            line = f"  {k:14s} success {p['success']:.3f}  mean P_F {p['p_f']:.3f}"
            d = a["thompson_minus"].get(k)
            if d:
                line += (
                    f"  thompson - it: {100 * d['mean']:+.1f} pp "
                    f"[{100 * d['ci95'][0]:+.1f}, {100 * d['ci95'][1]:+.1f}]"
                )
            print(line)
    print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
