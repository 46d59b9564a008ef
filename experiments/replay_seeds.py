"""The reproduction's `original` runs replayed with more policy seeds: how much of
a pulls-to-3% figure is the one seed each run gets.

The full reproduction (``python experiments/reproduce.py``) gives each of its
100 objects one run: one shared ``1000 x 1000`` outcome table, every policy
replaying it once with the run's seed. The policies' own draws are then one
sample each, and the mean curve's pulls to 3% moves with them (a checkpoint is
100 pulls; near 3% the mean curve climbs ~0.005 a checkpoint). This script
rebuilds the same 100 tables (same objects, problems and seeds) and replays
the chosen policies on each with ``--seeds`` planner seeds. Seed 0 is the
reproduction's own (its curves are checked against
``experiments/out/original/fig1_curves.npz`` when that file is there); the
others are ``run_seed + j * 10**9``, seeds no run uses.

Printed, per policy, on the code's table truth and on fresh truth (the held
arms judged on 1,000 samples no policy saw, as the reproduction's second
reading):

* pulls to 3% on the mean curve over all ``100 x seeds`` runs (the policy's
  randomness averaged out), and per seed (its median and range);
* the ratio to plain Thompson on the pooled curves, with a bootstrap over
  objects (``--boot`` resamples, the policies' curves resampled together), and
  per seed (Thompson's and the policy's curves from the same seed);
* the mean normalised P_F over :data:`WINDOW`, and its paired difference to
  Dex-Net's rule over objects;

then the shortfall of the arm held at :data:`DEFICIT_AT` pulls split into
within its near kernel neighbours and beyond them (:func:`split_deficit`),
and each policy by how well near kernel pairs agree on the object's table
(:func:`neighbour_agreement`, :func:`by_agreement`).

    python experiments/replay_seeds.py --seeds 10 --processes 2
    python experiments/replay_seeds.py --objects 4 --seeds 2     # a smoke run
    python experiments/replay_seeds.py --plot-only              # redraw the figure
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from paths import KIMIA99, OUT

from mabgrasp.experiments.curves import pulls_to_mean_within
from mabgrasp.experiments.output import atomic_write_text, curve_styles
from mabgrasp.experiments.paper import settings
from mabgrasp.experiments.parallel import StudyPool
from mabgrasp.experiments.runs import checkpoints, run_problem, run_seed
from mabgrasp.experiments.shared_runs import fresh_curve, fresh_lookup, play_all, shared_table

#: Policies replayed by default: plain Thompson (the ratio's denominator), the
#: correlated pair and Dex-Net 1.0's rule.
POLICIES = ("thompson", "thompson-corr", "ttts-corr", "dexnet")

#: Checkpoint (pulls) at which the recommendations' shortfall is split
#: (:func:`split_deficit`): 500 pulls after the initial 1,000, where the
#: correlated policies' mean curves stand just under the 3% line.
DEFICIT_AT = 1500

#: Offset between policy seeds (run seeds of the reproduction are 0..99).
SEED_STRIDE = 10**9

#: Checkpoints (pulls) over which a policy's per-object value is averaged: the
#: stretch after the initial 1,000 pulls in which pulls to 3% is decided.
WINDOW = (1100, 2000)


def policy_seed(cfg, i: int, j: int) -> int:
    """Planner seed of run ``i``'s ``j``-th replay (``j = 0``: the reproduction's)."""
    return run_seed(cfg, i) + j * SEED_STRIDE


def _one(args) -> dict:
    """Run ``i``: its table built once, every policy replayed with each seed."""
    cfg, i, n_seeds = args
    import warnings

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec, problem = run_problem(cfg, i)
    sampler, outcomes, truth = shared_table(problem, cfg, run_seed(cfg, i))
    t = checkpoints(cfg).size
    curves = {s.label: np.empty((n_seeds, t), np.float32) for s in cfg.policies}
    held = {s.label: np.empty((n_seeds, t), np.int64) for s in cfg.policies}
    for j in range(n_seeds):
        played = play_all(cfg, outcomes, truth, policy_seed(cfg, i, j), problem)
        for label, rec in played.items():
            curves[label][j] = rec["norm_pf"]
            held[label][j] = rec["best"]
    # The reproduction's second reading: every held arm judged on fresh samples.
    lookup, best = fresh_lookup(sampler, truth, [h.ravel() for h in held.values()], cfg)
    fresh = {k: np.stack([fresh_curve(row, lookup, best) for row in h]).astype(np.float32)
             for k, h in held.items()}
    lists = _near_lists(problem)
    k = int(np.searchsorted(checkpoints(cfg), DEFICIT_AT))
    deficit = {label: split_deficit(h[:, k], truth, lists) for label, h in held.items()}
    return {"index": i, "spec": spec, "curves": curves, "fresh": fresh, "deficit": deficit,
            "seconds": time.perf_counter() - t0,
            "neighbours": neighbour_agreement(truth, lists)}


def _near_lists(problem):
    """The neighbour lists of :data:`~mabgrasp.bandits.correlated.DEFAULT_KERNEL`
    over this problem's candidates."""
    from mabgrasp.bandits.correlated import DEFAULT_KERNEL
    from mabgrasp.bandits.similarity import GraspFeatures, neighbour_lists

    return neighbour_lists(DEFAULT_KERNEL, GraspFeatures.of(problem.candidates))


def split_deficit(arms: np.ndarray, truth: np.ndarray, lists, near: float = 0.8) -> np.ndarray:
    """Each recommendation's shortfall ``1 - P_F(a) / max P_F``, split in two.

    ``within``: what the best arm among ``a``'s near neighbours (``k >= near``,
    ``a`` itself included) has over ``a``, the part a better pick inside the
    right neighbourhood would recover; ``region``: the rest, ``1 - max_near /
    max P_F``, the part only finding another neighbourhood recovers.

    Returns
    -------
    (n, 2) float64: ``within``, ``region`` per recommended arm.
    """
    best = truth.max()
    out = np.empty((arms.size, 2))
    for r, a in enumerate(np.asarray(arms, dtype=np.int64)):
        lo, hi = lists.indptr[a], lists.indptr[a + 1]
        nb = lists.indices[lo:hi][lists.weights[lo:hi] >= near]
        top = max(truth[a], truth[nb].max() if nb.size else truth[a])
        out[r] = ((top - truth[a]) / best, 1.0 - top / best)
    return out


def neighbour_agreement(truth: np.ndarray, lists, near: float = 0.8) -> dict:
    """How far the policies' kernel is right on this object's table.

    Over the pairs of distinct arms with ``k >= near`` in ``lists`` (what
    thompson-corr treats as nearly one grasp): the correlation of their table
    truths, the mean absolute difference of the truths, and the same among the
    pairs whose first arm is within 10% of the best (where the choice is made).
    """
    rows, cols, w = lists.pairs()
    sel = w >= near
    r, c = rows[sel], cols[sel]
    top = truth[r] >= 0.9 * truth.max()
    gap = np.abs(truth[r] - truth[c])
    return {"pairs": int(sel.sum()),
            "rho": float(np.corrcoef(truth[r], truth[c])[0, 1]) if sel.sum() > 2 else np.nan,
            "abs_diff": float(gap.mean()) if sel.any() else np.nan,
            "top_pairs": int(top.sum()),
            "top_abs_diff": float(gap[top].mean()) if top.any() else np.nan}


def _to3(grid: np.ndarray, curves: np.ndarray) -> float:
    return pulls_to_mean_within(grid, curves.astype(np.float64), 0.03)


def _window(grid: np.ndarray, per_object: np.ndarray) -> np.ndarray:
    """(objects,) mean of ``(objects, T)`` curves over the checkpoints in :data:`WINDOW`."""
    lo, hi = (int(np.searchsorted(grid, w)) for w in WINDOW)
    return per_object[:, lo:hi + 1].mean(axis=1)


def summarise(grid: np.ndarray, curves: dict, base: str, n_boot: int, seed: int) -> dict:
    """Pulls to 3% pooled and per seed, and ratios to ``base``.

    Parameters
    ----------
    grid : (T,) int
    curves : dict label -> (objects, seeds, T) float32
    base : str
        The ratios' denominator (plain Thompson).
    n_boot : int
        Bootstrap resamples over objects.
    """
    rng = np.random.default_rng(seed)
    n_obj, n_seeds, _ = curves[base].shape
    # Objects are the units: a resample draws objects, each with all its seeds.
    per_object = {k: v.mean(axis=1) for k, v in curves.items()}
    boots = rng.integers(0, n_obj, size=(n_boot, n_obj))
    base_boot = np.array([_to3(grid, per_object[base][b]) for b in boots])
    window = {k: _window(grid, v) for k, v in per_object.items()}
    base_pooled = _to3(grid, per_object[base])
    base_seeds = np.array([_to3(grid, curves[base][:, j]) for j in range(n_seeds)])
    out = {}
    for label, c in curves.items():
        pooled = _to3(grid, per_object[label])
        seeds = np.array([_to3(grid, c[:, j]) for j in range(n_seeds)])
        s = {"pooled": pooled, "per_seed": seeds.tolist(),
             "pooled_ratio": pooled / base_pooled,
             "per_seed_ratio": (seeds / base_seeds).tolist()}
        if label != base and n_boot:
            ratio = np.array([_to3(grid, per_object[label][b]) for b in boots]) / base_boot
            s["boot_ratio_q05_q50_q95"] = np.quantile(ratio, [0.05, 0.5, 0.95]).tolist()
            s["boot_share_le_0.5"] = float(np.mean(ratio <= 0.5))
        for at in (1500, 2000):
            k = int(np.searchsorted(grid, at))
            s[f"mean_at_{at}"] = float(per_object[label][:, k].mean())
        value = window[label]
        s["window_mean"] = float(value.mean())
        if label not in (base, "dexnet") and "dexnet" in window:
            d = value - window["dexnet"]
            s["minus_dexnet"] = float(d.mean())
            s["minus_dexnet_se"] = float(d.std(ddof=1) / np.sqrt(d.size))
        out[label] = s
    return out


def by_agreement(grid: np.ndarray, curves: dict, neighbours: list, key: str = "top_abs_diff",
                 groups: int = 3) -> dict:
    """Per-object value of each policy against how well the kernel's near
    pairs agree on that object (``neighbours[i][key]``).

    Each object's value is its mean normalised P_F over :data:`WINDOW`,
    averaged over seeds. Returned: the Spearman correlation of ``key`` with
    thompson-corr's value and with its gain over Thompson, and pulls to 3%
    (pooled over seeds) of each policy within ``groups`` equal-count groups of
    objects sorted by ``key`` (objects without a near pair in the top 10% are
    left out).
    """
    from scipy.stats import spearmanr

    x = np.array([n[key] for n in neighbours], dtype=np.float64)
    value = {p: _window(grid, c.mean(axis=1)) for p, c in curves.items()}
    ok = np.isfinite(x)
    out = {"key": key, "objects": int(ok.sum()), "window": list(WINDOW)}
    if "thompson-corr" in value:
        gain = value["thompson-corr"] - value["thompson"]
        out["spearman_value"] = float(spearmanr(x[ok], value["thompson-corr"][ok])[0])
        out["spearman_gain"] = float(spearmanr(x[ok], gain[ok])[0])
    idx = np.flatnonzero(ok)
    order = idx[np.argsort(x[idx], kind="stable")]
    out["groups"] = []
    for part in np.array_split(order, groups):
        out["groups"].append({
            "range": [float(x[part].min()), float(x[part].max())], "objects": int(part.size),
            "pulls_to_3pct": {p: _to3(grid, c[part].mean(axis=1)) for p, c in curves.items()},
            "window_mean": {p: float(v[part].mean()) for p, v in value.items()}})
    return out


def _print_agreement(a: dict) -> None:
    print(f"\n-- by how well near kernel pairs (k >= 0.8, first arm within 10% of the best) "
          f"agree on the table: {a['key']}, {a['objects']} objects --")
    if "spearman_value" in a:
        print(f"Spearman with thompson-corr's mean normalised P_F over {a['window'][0]:,}-"
              f"{a['window'][1]:,} pulls: {a['spearman_value']:+.2f}; with its gain over "
              f"Thompson there: {a['spearman_gain']:+.2f}")
    for g in a["groups"]:
        cells = "  ".join(f"{p} {v:,.0f} ({g['window_mean'][p]:.3f})"
                          for p, v in g["pulls_to_3pct"].items())
        print(f"  {a['key']} in [{g['range'][0]:.4f}, {g['range'][1]:.4f}], "
              f"{g['objects']} objects: to 3% (window mean)  {cells}")


def _check_seed0(grid: np.ndarray, curves: dict, objects: int) -> str:
    """Seed 0 against the reproduction's own curves, when they are on disk."""
    path = OUT / "original" / "fig1_curves.npz"
    if not path.exists():
        return "no reproduction curves to check against"
    ref = np.load(path)
    worst = 0.0
    for label, c in curves.items():
        if label not in ref:
            continue
        worst = max(worst, float(np.max(np.abs(ref[label][:objects] - c[:, 0]))))
    return f"seed 0 against {path.name}: largest difference {worst:.2e}"


def plot(grid: np.ndarray, readings: dict, path: Path, span=(800, 4000)) -> Path:
    """Mean normalised P_F against pulls, one panel per truth reading: each
    policy's curve over all runs, with the band between its lowest and highest
    single-seed mean curve, and the 3% line.

    Parameters
    ----------
    grid : (T,) int
    readings : dict
        reading -> label -> (objects, seeds, T) curves.
    path : Path
        PNG written atomically.
    """
    from mabgrasp.pictures import pyplot as _pyplot
    from mabgrasp.pictures import save_figure

    plt = _pyplot()
    fig, axes = plt.subplots(1, len(readings), figsize=(5.2 * len(readings), 4.0),
                             sharey=True, squeeze=False)
    keep = (grid >= span[0]) & (grid <= span[1])
    x = grid[keep]
    for ax, (reading, curves) in zip(axes[0], readings.items(), strict=True):
        for (label, c), (colour, style) in zip(curves.items(), curve_styles(len(curves)),
                                               strict=True):
            seeds = c[:, :, keep].mean(axis=0)  # (seeds, T): each seed's mean curve
            line, = ax.plot(x, c[:, :, keep].mean(axis=(0, 1)), label=label, lw=1.6,
                            color=colour, ls=style)
            ax.fill_between(x, seeds.min(axis=0), seeds.max(axis=0), color=line.get_color(),
                            alpha=0.18, lw=0)
        ax.axhline(0.97, color="grey", lw=0.8, ls="--")
        ax.set_title(f"{reading} truth: {c.shape[0]} objects x {c.shape[1]} seeds")
        ax.set_xlabel("pulls (the first 1,000: every arm once)")
        ax.set_ylim(0.8, 1.0)
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("mean normalised P_F (band: seeds' range)")
    axes[0, 0].legend(loc="lower right")
    save_figure(fig, path)
    plt.close(fig)
    return path


def _print_summary(reading: str, summary: dict) -> None:
    what = ("table truth, the code's reading" if reading == "table" else
            "fresh truth: 1,000 samples no policy saw")
    print(f"\n-- {what} --")
    print(f"{'policy':15s} {'pooled':>7s} {'ratio':>6s} {'boot 5-50-95%':>19s} {'P(<=.5)':>7s} "
          f"{'seed 0':>7s} {'seeds median [range]':>22s} {'@1500':>7s} {'@2000':>7s} "
          f"{'window':>7s} {'- dexnet':>16s}")
    for label, s in summary.items():
        seeds = np.array(s["per_seed"])
        boot = s.get("boot_ratio_q05_q50_q95")
        bt = "" if boot is None else "/".join(f"{b:.2f}" for b in boot)
        share = "" if boot is None else f"{s['boot_share_le_0.5']:.2f}"
        vs = (f"{s['minus_dexnet']:+.4f}+-{s['minus_dexnet_se']:.4f}"
              if "minus_dexnet" in s else "")
        print(f"{label:15s} {s['pooled']:7.0f} {s['pooled_ratio']:6.2f} {bt:>19s} {share:>7s} "
              f"{seeds[0]:7.0f} {np.median(seeds):8.0f} [{seeds.min():.0f}, {seeds.max():.0f}]"
              f"{'':>4s} {s['mean_at_1500']:7.4f} {s['mean_at_2000']:7.4f} "
              f"{s['window_mean']:7.4f} {vs:>16s}")
        if label != "thompson":
            r = np.array(s["per_seed_ratio"])
            print(f"{'':15s} per-seed ratio to thompson: median {np.median(r):.2f}, "
                  f"[{r.min():.2f}, {r.max():.2f}], {int((r <= 0.5).sum())}/{r.size} at <= 0.5")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="planner seeds per object")
    ap.add_argument("--objects", type=int, default=100)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--boot", type=int, default=2000, help="bootstrap resamples over objects")
    ap.add_argument("--policies", nargs="+", default=list(POLICIES))
    ap.add_argument("--out", default=str(OUT / "replay_seeds.json"))
    ap.add_argument("--plot-only", action="store_true",
                    help="redraw the figure from the curves beside --out")
    args = ap.parse_args(argv)
    if args.plot_only:
        data = np.load(Path(args.out).with_suffix(".npz"))
        readings = {"table": {k: data[k] for k in data if k != "grid" and " " not in k},
                    "fresh": {k[:-6]: data[k] for k in data if k.endswith(" fresh")}}
        print(f"wrote {plot(data['grid'], readings, Path(args.out).with_suffix('.png'))}")
        return
    if args.seeds < 1 or args.objects < 1:
        ap.error("--seeds and --objects must be >= 1")
    if "thompson" not in args.policies:
        ap.error("--policies must include thompson (the ratios' denominator)")
    from tqdm.auto import tqdm

    study = settings(False, os.path.relpath(KIMIA99), 0, "original")["study"]
    specs = {s.label: s for s in study.policies}
    unknown = [p for p in args.policies if p not in specs]
    if unknown:
        ap.error(f"not a policy of the original study: {', '.join(unknown)}")
    # The study's fresh_top (100): the fresh reading judges what the reproduction's does.
    cfg = replace(study, runs=args.objects, policies=tuple(specs[p] for p in args.policies))
    grid = checkpoints(cfg)
    t0 = time.perf_counter()
    jobs = [(cfg, i, args.seeds) for i in range(args.objects)]
    with StudyPool(args.processes) as pool:
        results = list(tqdm(pool.map(_one, jobs), total=len(jobs), desc="objects", unit="obj"))
    curves = {p: np.stack([r["curves"][p] for r in results]) for p in args.policies}
    fresh = {p: np.stack([r["fresh"][p] for r in results]) for p in args.policies}
    print(f"\n== original, {args.objects} objects x {args.seeds} policy seeds, K = 1000 "
          f"({time.perf_counter() - t0:.0f} s) ==")
    print(_check_seed0(grid, curves, args.objects))
    summary = {}
    for reading, c in (("table", curves), ("fresh", fresh)):
        summary[reading] = summarise(grid, c, "thompson", args.boot, seed=0)
        _print_summary(reading, summary[reading])
    print(f"\n-- the shortfall 1 - P_F/best of the arm held at {DEFICIT_AT:,} pulls (table "
          "truth), mean over runs: within its near neighbours (k >= 0.8) / beyond them --")
    deficit = {}
    for label in args.policies:
        d = np.concatenate([r["deficit"][label] for r in results])
        deficit[label] = {"within": float(d[:, 0].mean()), "region": float(d[:, 1].mean()),
                          "runs": int(d.shape[0])}
        print(f"  {label:15s} {d[:, 0].mean():.4f} / {d[:, 1].mean():.4f} "
              f"(total {d.sum(axis=1).mean():.4f}; {d.shape[0]} runs)")
    agreement = by_agreement(grid, curves, [r["neighbours"] for r in results])
    _print_agreement(agreement)
    report = {"args": vars(args), "summary": summary, "by_agreement": agreement,
              "deficit_at": DEFICIT_AT, "deficit": deficit,
              "objects": [{"spec": r["spec"], "neighbours": r["neighbours"]} for r in results]}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(report, indent=1, default=float))
    png = Path(args.out).with_suffix(".png")
    np.savez_compressed(Path(args.out).with_suffix(".npz"), grid=grid, **curves,
                        **{f"{k} fresh": v for k, v in fresh.items()})
    print(f"wrote {args.out} and {plot(grid, {'table': curves, 'fresh': fresh}, png)}")


if __name__ == "__main__":
    main()
