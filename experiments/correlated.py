"""Correlated rewards across nearby grasps (issue 15): kernel Thompson sampling
against plain Thompson and Dex-Net 1.0's rule, with interval coverage.

Runs are the reproduction's objects and seeds under each protocol of the
paper issue (:mod:`mabgrasp.config.presets`: ``original``, what the paper's code
did, and ``stated``, its text; as :func:`mabgrasp.experiments.runs.run_problem`:
a Kimia-99 shape per run, K = 1000 candidates, brute-force truth with the
leaders refined, every arm pulled ``init_pulls`` times first as the protocol
says), with the rewards drawn live from the protocol's reproducible sampler
(under ``original`` the reproduction replays a shared table of these
rewards; live, the planner's fused loop evaluates them in numba). Truth here is cheaper than
the reproduction's (``--truth-samples``, default 400, samples a grasp, the
24 leaders refined from 4,000 more, up to 4 rounds); normalised P_F of an arm
outside the refined leaders carries ~0.025 of noise, unbiased, which averages
out over runs. Each policy plans 15,000 pulls on every run; the
returned arm's true P_F is then re-estimated from 10,000 fresh samples (a
block of pull indices no plan or truth used), so coverage is judged against a
truth with standard error <= 0.005.

Printed, per noise setting:

* pulls to 3% of the best on the mean normalised P_F curve, and the mean
  normalised P_F at 15,000 pulls with its standard error over runs;
* coverage of the returned arm's 95% interval: the planner's (own pulls, what
  the stopping rules use), the same with a Bonferroni correction over the K
  arms (level 1 - 0.05 / K), the verified interval (Clopper-Pearson from
  ``--verify`` fresh samples of the returned arm, :mod:`mabgrasp.planning.verify`),
  and the smoothed intervals of the correlated model: Dex-Net's plain sums
  (what Dex-Net 1.0 would have claimed) and the capped ones; and each one's
  mean width;
* ``--sweep``: the kernel's length scales on a few objects;
* ``--correlation``: the empirical correlation of neighbours' rewards (same
  pull index, common random numbers) and of their true P_F, binned by kernel
  value, per object.

    python experiments/correlated.py --runs 200 --processes 2
    python experiments/correlated.py --runs 0 --sweep 6 --correlation 6
    python experiments/correlated.py --runs 0 --ablation 100 --protocols original \
        --out experiments/out/correlated_ablation.json
    python experiments/correlated.py --runs 0 --scales 100 --position line \
        --out experiments/out/correlated_scales_line.json
    python experiments/correlated.py --runs 6 --quick      # a smoke run
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from paths import KIMIA99, OUT

from mabgrasp.experiments.curves import pulls_to_mean_within
from mabgrasp.experiments.output import atomic_write_text
from mabgrasp.experiments.parallel import StudyPool
from mabgrasp.experiments.runs import TRUTH_START, ground_truth, run_problem, run_seed
from mabgrasp.experiments.setups import PROTOCOLS
from mabgrasp.experiments.study import StudyConfig

DATASET = str(KIMIA99)

#: label -> (registry name, keyword arguments).
POLICIES = {
    "thompson": ("thompson", {}),
    "thompson-corr": ("thompson-corr", {}),
    "thompson-corr lcb": ("thompson-corr", {"recommend": "lcb"}),
    "ttts-corr": ("ttts-corr", {}),
    "dexnet": ("dexnet", {}),
}

#: Fresh samples of the returned arm behind its verified interval.
VERIFY_SAMPLES = 500

#: Samples that re-estimate each returned arm's P_F, and where they start.
CHECK_SAMPLES = 10_000
CHECK_START = TRUTH_START + (1 << 30)


def _covers(lo: float, hi: float, p: float) -> bool:
    return bool(lo <= p <= hi)


def prepare(cfg: StudyConfig, i: int) -> dict:
    """Run ``i``: the object, seeds and problem of the reproduction's run ``i``
    under ``cfg.protocol``, its truth and a live sampler (no outcome table)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec, problem = run_problem(cfg, i)
    sampler = problem.sampler(run_seed(cfg, i))
    p_f, std_err = ground_truth(sampler, cfg.truth_samples, cfg.refine_arms, cfg.refine_samples)
    return {"spec": spec, "problem": problem, "truth": p_f, "truth_se": std_err,
            "source": sampler}


def _one(args) -> dict:
    """All policies on run ``i`` of ``cfg``; curves, returned arms, intervals."""
    cfg, i, policies, horizon, check_every, n_verify = args
    from mabgrasp.bandits._beta import beta_interval
    from mabgrasp.bandits.registry import make_policy
    from mabgrasp.planning.planner import Planner, build_stopping
    from mabgrasp.planning.verify import verify

    t0 = time.perf_counter()
    run = prepare(cfg, i)
    times = {"prepare": time.perf_counter() - t0}
    truth = run["truth"]
    grid = np.arange(check_every, horizon + 1, check_every)
    out = {"index": i, "spec": run["spec"], "policies": {}}
    for label, (name, kw) in policies.items():
        # The planner's prepare gives the policy the grasp features (the
        # sampler's problem): the correlated policies build their lists there.
        pol = make_policy(name, **kw)
        # One sampler for every policy of the run: rewards are pure functions
        # of (seed, arm, pull), and its shape-grid cache is then sampled once.
        planner = Planner(run["source"], pol,
                          build_stopping(horizon), seed=run_seed(cfg, i),
                          check_every=check_every, init_pulls=cfg.init_pulls)
        res = planner.run()
        tr = res.trace
        idx = np.searchsorted(tr["pulls"], grid)
        best = tr["best"][idx]
        rec = {"norm_pf": truth[best] / max(truth.max(), 1e-12), "arm": int(res.best_arm),
               "own": (res.ci_low, res.ci_high), "own_pulls": float(planner.counts[res.best_arm]),
               "decision_us": 1e6 * res.decision_s / res.pulls}
        k = planner.posterior.n_arms
        lo, hi = beta_interval(planner.posterior.alpha[[res.best_arm]],
                               planner.posterior.beta[[res.best_arm]], 0.025 / k)
        rec["own_bonferroni"] = (float(lo[0]), float(hi[0]))
        if n_verify:
            v = verify(planner.source, res.best_arm, n_verify)
            rec["verified"] = (v.ci_low, v.ci_high)
        if hasattr(pol, "smoothed"):
            for key, capped in (("smoothed_plain", False), ("smoothed_capped", True)):
                a, b = pol.smoothed(planner.posterior, capped=capped)
                lo, hi = beta_interval(a[[res.best_arm]], b[[res.best_arm]], 0.025)
                rec[key] = (float(lo[0]), float(hi[0]))
        out["policies"][label] = rec
    times["policies"] = time.perf_counter() - t0 - times["prepare"]
    arms = sorted({r["arm"] for r in out["policies"].values()})
    check = run["source"].brute_force(
        CHECK_SAMPLES, arms=np.array(arms), start=CHECK_START)
    p_check = dict(zip(arms, check.p_f.tolist(), strict=True))
    for rec in out["policies"].values():
        rec["p_check"] = p_check[rec["arm"]]
    out["seconds"] = time.perf_counter() - t0
    out["times"] = {**times, "check": out["seconds"] - sum(times.values())}
    return out


def summarise(results: list, horizon: int, check_every: int) -> dict:
    grid = np.arange(check_every, horizon + 1, check_every)
    summary = {}
    for label in results[0]["policies"]:
        recs = [r["policies"][label] for r in results]
        curves = np.stack([r["norm_pf"] for r in recs])
        final = curves[:, -1]
        s = {"pulls_to_3pct": pulls_to_mean_within(grid, curves, 0.03),
             "norm_pf_final": float(final.mean()),
             "norm_pf_final_se": float(final.std(ddof=1) / math.sqrt(len(final))),
             "decision_us": float(np.mean([r["decision_us"] for r in recs]))}
        for key in INTERVALS:
            if key in recs[0]:
                s[f"cover_{key}"] = float(np.mean([_covers(*r[key], r["p_check"])
                                                   for r in recs]))
                s[f"width_{key}"] = float(np.mean([r[key][1] - r[key][0] for r in recs]))
        summary[label] = s
    return summary


#: The intervals of the returned arm whose coverage is reported: key -> column.
INTERVALS = {"own": "own", "own_bonferroni": "own/K", "verified": "verified",
             "smoothed_plain": "Dex-Net", "smoothed_capped": "capped"}


def _print_summary(setting: str, n: int, summary: dict, horizon: int) -> None:
    print(f"\n== {setting}: {n} runs, K = 1000, {horizon:,} pulls; coverage (mean width) "
          "of the returned arm's 95% interval ==")
    print(f"{'policy':18s} {'to 3%':>6s} {'norm P_F @T':>16s} "
          + "".join(f"{c:>15s}" for c in INTERVALS.values()) + f" {'us/pull':>8s}")
    for label, s in summary.items():
        cells = "".join(
            f"{s[f'cover_{k}']:8.3f} ({s[f'width_{k}']:.3f})" if f"cover_{k}" in s
            else f"{'':15s}" for k in INTERVALS)
        print(f"{label:18s} {s['pulls_to_3pct']:6.0f} {s['norm_pf_final']:9.4f} "
              f"+-{s['norm_pf_final_se']:.4f} {cells} {s['decision_us']:8.1f}")


def sweep(cfg: StudyConfig, objects: int, horizon: int, check_every: int, pool) -> dict:
    """Normalised P_F at a few budgets for a grid of length scales (first runs)."""
    from mabgrasp.bandits.similarity import KernelConfig

    policies = {"thompson": ("thompson", {}), "dexnet": ("dexnet", {})}
    for lc in (0.75, 1.5, 3.0):
        for la in (0.08, 0.15, 0.3):
            policies[f"corr lc={lc} la={la}"] = (
                "thompson-corr", {"kernel": KernelConfig(center_scale=lc, angle_scale=la)})
    for cap in (5.0, 60.0, None):
        policies[f"corr cap={cap}"] = ("thompson-corr", {"cap": cap})
    policies["corr angle not periodic"] = ("thompson-corr",
                                           {"kernel": KernelConfig(periodic=False)})
    policies["corr tol=0.01"] = ("thompson-corr", {"kernel": KernelConfig(tol=0.01)})
    jobs = [(cfg, i, policies, horizon, check_every, 0) for i in range(objects)]
    res = list(pool.map(_one, jobs))
    grid = np.arange(check_every, horizon + 1, check_every)
    marks = [m for m in (2000, 5000, 15000) if m <= horizon]
    print(f"\n-- length-scale sweep, {objects} objects ({[r['spec'] for r in res]}) --")
    print("mean normalised P_F at " + ", ".join(f"{m}" for m in marks) + " pulls")
    table = {}
    for label in policies:
        curves = np.stack([r["policies"][label]["norm_pf"] for r in res])
        vals = [float(curves[:, np.searchsorted(grid, m)].mean()) for m in marks]
        table[label] = vals
        print(f"  {label:24s} " + "  ".join(f"{v:.4f}" for v in vals))
    return table


def correlation(cfg: StudyConfig, objects: int, position: str) -> dict:
    """Empirical reward and P_F correlation of neighbours, by kernel value: the
    correlated policies' kernel (``"line"``, :data:`DEFAULT_KERNEL`) or the
    centre kernel at :class:`KernelConfig`'s defaults (``"center"``, their
    former default)."""
    from mabgrasp.bandits.correlated import DEFAULT_KERNEL
    from mabgrasp.bandits.similarity import GraspFeatures, KernelConfig, neighbour_lists

    kernel = DEFAULT_KERNEL if position == "line" else KernelConfig()
    edges = np.array([0.05, 0.2, 0.4, 0.6, 0.8, 1.0])
    print("\n-- neighbours: mean correlation of rewards (same pull index, 300 pulls) and "
          "of true P_F, by kernel value --")
    print("  object" + "".join(f"  k in [{a:.2f},{b:.2f})" for a, b in zip(edges[:-1],
                                                                          edges[1:],
                                                                          strict=True)))
    out = {}
    for i in range(objects):
        run = prepare(cfg, i)
        cand = run["problem"].candidates
        lists = neighbour_lists(kernel, GraspFeatures.of(cand))
        x = run["source"].outcome_table(300).outcomes.astype(np.float64)
        x = x - x.mean(axis=1, keepdims=True)
        sd = np.sqrt((x * x).mean(axis=1))
        r, c, w = lists.pairs()
        ok = (sd[r] > 0) & (sd[c] > 0)
        rho = np.full(r.size, np.nan)
        rho[ok] = (x[r[ok]] * x[c[ok]]).mean(axis=1) / (sd[r[ok]] * sd[c[ok]])
        truth = run["truth"]
        cells = []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            sel = (w >= a) & (w < b) & ok
            pf = (np.corrcoef(truth[r[sel]], truth[c[sel]])[0, 1] if sel.sum() > 2
                  else float("nan"))
            cells.append((float(np.nanmean(rho[sel])) if sel.any() else float("nan"),
                          float(pf), int(sel.sum())))
        out[run["spec"]] = cells
        name = Path(run["spec"]).stem
        print(f"  {name:18s}" + "".join(f"  r={a:+.2f} pf={b:+.2f}  " for a, b, _ in cells))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="0: only --sweep/--correlation")
    ap.add_argument("--horizon", type=int, default=15_000)
    ap.add_argument("--check-every", type=int, default=100)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--protocols", nargs="+", default=list(PROTOCOLS), choices=PROTOCOLS)
    ap.add_argument("--verify", type=int, default=VERIFY_SAMPLES,
                    help="fresh samples of each returned arm for its verified interval")
    ap.add_argument("--sweep", type=int, default=0, help="objects in the length-scale sweep")
    ap.add_argument("--sweep-seed", type=int, default=1,
                    help="study seed of the sweep's runs (1: objects and seeds held out from "
                         "the main study's seed 0)")
    ap.add_argument("--correlation", type=int, default=0, help="objects in the correlation table")
    ap.add_argument("--ablation", type=int, default=0,
                    help="held-out runs (--sweep-seed) of Dex-Net's rule against thompson-corr, "
                         "one difference at a time, and caps")
    ap.add_argument("--scales", type=int, default=0,
                    help="held-out runs (--sweep-seed) of thompson-corr's length scales")
    ap.add_argument("--position", default="center", choices=("center", "line"),
                    help="the kernel's position in --scales and --correlation "
                         "(KernelConfig.position; line: the policies' DEFAULT_KERNEL there)")
    ap.add_argument("--split", type=int, default=0,
                    help="objects in the split-scheme subsets comparison (starts Ray)")
    ap.add_argument("--split-round", type=int, default=None,
                    help="pulls a round of the --split plans (default: the scheme's)")
    ap.add_argument("--quick", action="store_true", help="truth from 200 samples, no refinement")
    ap.add_argument("--truth-samples", type=int, default=400)
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=list(POLICIES))
    ap.add_argument("--out", default=str(OUT / "correlated.json"))
    args = ap.parse_args(argv)
    from tqdm.auto import tqdm

    from mabgrasp.config.presets import get_protocol

    report = {"args": vars(args), "protocols": {}}
    scale_tables: dict = {}  # protocol -> this run's --scales table
    with StudyPool(args.processes) as pool:
        for setting in args.protocols:
            kw = ({"truth_samples": 200, "refine_arms": 0} if args.quick else
                  {"truth_samples": args.truth_samples, "refine_samples": 4000})
            cfg = StudyConfig(runs=max(1, args.runs), n_grasps=1000, horizon=args.horizon,
                              dataset=DATASET, protocol=setting, policies=(),
                              init_pulls=get_protocol(setting).experiment.init_pulls, **kw)
            pols = {k: POLICIES[k] for k in args.policies}
            jobs = [(cfg, i, pols, args.horizon, args.check_every, args.verify)
                    for i in range(args.runs)]
            t0 = time.perf_counter()
            entry = {}
            if jobs:
                results = []
                for r in tqdm(pool.map(_one, jobs), total=len(jobs), desc=setting, unit="run"):
                    results.append(r)
                    if len(results) % 5 == 0 and len(results) < len(jobs):
                        # Partial results on disk: a long study can be cut short.
                        part = {"args": vars(args), "runs_done": len(results),
                                "summary": summarise(results, args.horizon, args.check_every)}
                        atomic_write_text(args.out + ".partial",
                                          json.dumps(part, indent=1, default=float))
                summary = summarise(results, args.horizon, args.check_every)
                _print_summary(setting, len(results), summary, args.horizon)
                print(f"({time.perf_counter() - t0:.0f} s)")
                entry["summary"] = summary
                entry["runs"] = [{"spec": r["spec"], "seconds": r["seconds"], "policies": {
                    k: {kk: vv for kk, vv in v.items() if kk != "norm_pf"}
                    for k, v in r["policies"].items()}} for r in results]
            if args.sweep:
                entry["sweep"] = sweep(replace(cfg, seed=args.sweep_seed), args.sweep,
                                       args.horizon, args.check_every, pool)
            if args.ablation or args.scales:
                # Beside this script (experiments/ is not a package).
                from correlated_held_out import ablation, scales

                held_out = replace(cfg, seed=args.sweep_seed)
            if args.ablation:
                entry["ablation"] = ablation(held_out, args.ablation, args.horizon,
                                             args.check_every, pool, _one)
            if args.scales:
                entry["scales"] = scales(held_out, args.scales, args.horizon, args.check_every,
                                         pool, _one, args.position)
                scale_tables[setting] = entry["scales"]
            if args.correlation:
                entry["correlation"] = correlation(cfg, args.correlation, args.position)
            if args.split:
                from correlated_split import split_effect

                entry["split"] = split_effect(cfg, args.split, args.horizon, args.check_every,
                                              prepare, args.split_round)
            report["protocols"][setting] = entry
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(report, indent=1, default=float))
    if {"original", "stated"} <= set(scale_tables):
        from correlated_held_out import plot_scales

        plot_scales({args.position: scale_tables}, Path(args.out).with_suffix(".png"))
        print(f"wrote {Path(args.out).with_suffix('.png')}")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
