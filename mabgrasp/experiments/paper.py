"""The paper's experiments: Fig. 1, 4, 5, 6, Table I, timing, distributed schemes.

Each experiment writes PNG plots, CSV/JSON data and a markdown section into the
output folder; ``all`` runs everything and writes ``report.md``. The study
behind Fig. 1 and 4 (and reused by Fig. 5) is cached in the output folder, keyed
by its configuration, so running the figures one by one computes it once.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mabgrasp.experiments.common import (
    PolicySpec,
    StudyConfig,
    StudyPool,
    atomic_write_text,
    checkpoints,
    ensure_dir,
    paper_policies,
    per_run_within,
    prepare_run,
    pulls_to_mean_within,
    run_study,
    stack,
)
from mabgrasp.plotting import _pyplot, save_figure

#: The paper's numbers, for the side-by-side tables.
PAPER_PULLS_3PCT = {"uniform": 40_000, "pruning": 20_000, "thompson": 4000, "gittins": 4000}
PAPER_TABLE1 = {
    "sigma_phi": (4230, 5431, 6432),
    "sigma_t": (4210, 5207, 8763),
    "sigma_mu": (4985, 4456, 4876),
}
TABLE1_LEVELS = {
    "sigma_phi": (0.03, 0.12, 0.24),
    "sigma_t": (3.0, 12.0, 24.0),
    "sigma_mu": (0.05, 0.2, 0.4),
}
PAPER_MS_PER_ITER = {"uniform": 31.6, "pruning": 31.2, "thompson": 30.4, "gittins": 30.2}

EXPERIMENTS = ("fig1", "fig4", "fig5", "fig6", "table1", "timing", "distributed", "all")


def settings(quick: bool, dataset: str | None, seed: int) -> dict:
    """Sizes of every experiment, full or ``--quick``."""
    if quick:
        base = StudyConfig(runs=3, n_grasps=200, horizon=4000, truth_samples=200,
                           refine_arms=8, refine_samples=800, play_samples=100,
                           dataset=dataset, seed=seed, check_every=100,
                           policies=paper_policies((0.98, 0.99)))
        return {"study": base, "table1_runs": 2, "table1_horizon": 3000, "fig6_runs": 2,
                "timing_pulls": 1000, "dist_runs": 1}
    base = StudyConfig(runs=100, n_grasps=1000, horizon=40_000, truth_samples=1000,
                       play_samples=300, dataset=dataset, seed=seed, check_every=200,
                       policies=paper_policies((0.98, 0.99), adaptive_horizon=15_000))
    return {"study": base, "table1_runs": 10, "table1_horizon": 15_000, "fig6_runs": 20,
            "timing_pulls": 5000, "dist_runs": 3}


def _cached_study(cfg: StudyConfig, ctx: dict, name: str) -> list:
    """The study's results from ``out/.name.pkl`` if made with this config, else run."""
    path = ctx["out"] / f".{name}.pkl"
    if path.exists():
        try:
            with open(path, "rb") as f:
                key, results = pickle.load(f)
            if key == cfg.key():
                return results
        except (OSError, pickle.UnpicklingError, EOFError, ValueError):
            pass
    results = run_study(cfg, progress=ctx["progress"], desc=name, pool=ctx["pool"])
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump((cfg.key(), results), f)
    tmp.replace(path)
    return results


def _curve_plot(grid, curves: dict, ylabel: str, title: str, path: Path, *, ref=None,
                logx: bool = False) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, arr in curves.items():
        keep = ~np.isnan(arr).any(axis=0)
        g, a = grid[keep], arr[:, keep]
        mean = a.mean(axis=0)
        se = a.std(axis=0, ddof=1) / math.sqrt(a.shape[0]) if a.shape[0] > 1 else 0 * mean
        ax.plot(g, mean, label=label, lw=1.4)
        ax.fill_between(g, mean - se, mean + se, alpha=0.2)
    if ref is not None:
        ax.axhline(ref, color="k", lw=0.8, ls=":")
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel("pulls t")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save_figure(fig, path)


def _final(arr: np.ndarray) -> tuple[int, float]:
    """Last checkpoint every run reaches, and the mean there."""
    last = int(np.flatnonzero(~np.isnan(arr).any(axis=0))[-1])
    return last, float(arr[:, last].mean())


def _fmt_pulls(x: float) -> str:
    return "not reached" if not math.isfinite(x) else f"{int(x):,}"


def _write_csv(path: Path, header: list, rows: list) -> Path:
    lines = [",".join(header)] + [",".join(str(v) for v in r) for r in rows]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def exp_fig1(ctx) -> str:
    """Fig. 1: normalised P_F of the chosen grasp against pulls, and pulls to 3%."""
    cfg, out = ctx["study"], ctx["out"]
    res = _cached_study(cfg, ctx, "study")
    grid = checkpoints(cfg)
    curves = {p.label: stack(res, p.label, "norm_pf") for p in cfg.policies}
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)",
                f"Fig. 1: {cfg.runs} runs, K={cfg.n_grasps} (mean ± s.e.)",
                out / "fig1_normalized_pf.png", ref=0.97)
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)", "Fig. 1 (log pulls)",
                out / "fig1_normalized_pf_logx.png", ref=0.97, logx=True)
    rows, table = [], []
    for label, arr in curves.items():
        mean_t = pulls_to_mean_within(grid, arr)
        per = per_run_within(grid, arr)
        fin = per[np.isfinite(per)]
        paper = PAPER_PULLS_3PCT.get(label.split()[0], "")
        last, final = _final(arr)
        rows.append([label, mean_t, float(np.median(per)) if fin.size else math.inf,
                     int(fin.size), arr.shape[0], int(grid[last]), final, paper])
        table.append(f"| {label} | {_fmt_pulls(mean_t)} | "
                     f"{_fmt_pulls(float(np.median(per)))} | {fin.size}/{arr.shape[0]} | "
                     f"{int(grid[last]):,} | {final:.3f} | {paper if paper else '—'} |")
    _write_csv(out / "fig1_pulls_to_3pct.csv",
               ["policy", "mean_curve_pulls", "median_run_pulls", "runs_settled", "runs",
                "horizon", "final_norm_pf", "paper"], rows)
    np.savez_compressed(out / "fig1_curves.npz", grid=grid,
                        **{k.replace(" ", "_"): v for k, v in curves.items()})
    truth_se = float(np.mean([r["truth_se_best"] for r in res]))
    best = float(np.mean([r["truth_best"] for r in res]))
    return "\n".join([
        "## Fig. 1: normalised P_F of the chosen grasp",
        "",
        f"{cfg.runs} runs, each on an object drawn at random from "
        f"{'the built-in shapes' if cfg.dataset is None else cfg.dataset}; K = {cfg.n_grasps}; "
        f"ground truth from {cfg.truth_samples} brute-force samples per grasp, the "
        f"{cfg.refine_arms} leading grasps re-estimated from {cfg.refine_samples} fresh ones "
        f"(mean best P_F "
        f"{best:.3f}, its standard error {truth_se:.4f}; without the refinement the maximum "
        "of the noisy estimates overstates the best P_F, see the notes below).",
        "",
        "![Fig. 1](fig1_normalized_pf.png)",
        "",
        "Pulls until within 3% of the best grasp: *mean curve* is the first t after which the "
        "mean normalised P_F stays >= 0.97 (how the paper reads Fig. 1); *median run* is the "
        "median over runs of the t after which that run stays within 3%.",
        "",
        "| policy | mean curve | median run | runs settled | horizon | final norm. P_F | paper |",
        "|---|---|---|---|---|---|---|",
        *table,
        "",
    ])


def exp_fig4(ctx) -> str:
    """Fig. 4: width of the chosen grasp's 95% interval against pulls."""
    cfg, out = ctx["study"], ctx["out"]
    res = _cached_study(cfg, ctx, "study")
    grid = checkpoints(cfg)
    curves = {p.label: stack(res, p.label, "ci_width") for p in cfg.policies}
    _curve_plot(grid, curves, "95% credible interval width", "Fig. 4: confidence of the choice",
                out / "fig4_ci_width.png", logx=True)
    ts = sorted({t for t in (1000, 5000, 10_000, int(grid[-1])) if t <= grid[-1]})
    rows = [[label, *[float(np.nanmean(arr[:, np.searchsorted(grid, t)])) for t in ts]]
            for label, arr in curves.items()]
    _write_csv(out / "fig4_ci_width.csv", ["policy", *[f"t={t}" for t in ts]], rows)
    lines = ["## Fig. 4: width of the chosen grasp's 95% interval", "",
             "![Fig. 4](fig4_ci_width.png)", "",
             "| policy | " + " | ".join(f"t={t:,}" for t in ts) + " |",
             "|---|" + "---|" * len(ts)]
    for r in rows:
        lines.append("| " + " | ".join([r[0]] + [f"{v:.3f}" if v == v else "—"
                                                  for v in r[1:]]) + " |")
    return "\n".join(lines + [""])


def exp_fig5(ctx) -> str:
    """Fig. 5: GPIS-Blur of 3 objects with each method's grasp after 10,000 pulls."""
    from mabgrasp.planner import grasp_geometry
    from mabgrasp.plotting import draw_blur, draw_grasp

    cfg, out = ctx["study"], ctx["out"]
    res = _cached_study(cfg, ctx, "study")
    grid = checkpoints(cfg)
    t_at = min(10_000, int(grid[-1]))
    col = int(np.searchsorted(grid, t_at))
    plt = _pyplot()
    labels = ["brute force"] + [p.label for p in cfg.policies]
    n = min(3, len(res))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4))
    axes = np.atleast_1d(axes)
    colors = ["k", "tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:cyan",
              "tab:olive", "tab:pink", "tab:brown"]
    for ax, r in zip(axes, res[:n], strict=False):
        run = prepare_run(cfg, r["index"])
        problem, truth = run["problem"], run["truth"]
        draw_blur(ax, problem.gpis)
        arms = [int(np.argmax(truth))] + [int(r["policies"][p.label]["best"][col])
                                         for p in cfg.policies]
        for i, (arm, lab) in enumerate(zip(arms, labels, strict=True)):
            draw_grasp(ax, grasp_geometry(problem, arm), colors[i % len(colors)],
                       f"{lab}: {truth[arm]:.2f}")
        ax.legend(fontsize=6, loc="lower left", framealpha=0.8)
        ax.set_title(f"{Path(r['spec']).stem} (true P_F after {t_at:,} pulls)", fontsize=8)
    save_figure(fig, out / "fig5_grasps.png")
    return "\n".join(["## Fig. 5: chosen grasps on GPIS-Blur", "",
                      f"The grasp each method holds after {t_at:,} pulls, and the brute-force "
                      "best, on the first three objects; legends give the true P_F.", "",
                      "![Fig. 5](fig5_grasps.png)", ""])


def exp_fig6(ctx) -> str:
    """Fig. 6: the worst case, samples replayed in a misleading order."""
    base, out = ctx["study"], ctx["out"]
    keep = ("uniform", "pruning", "thompson", "gittins 0.98", "ttts")
    cfg = replace(base, runs=ctx["fig6_runs"], order="misleading",
                  policies=tuple(p for p in base.policies if p.label in keep))
    res = _cached_study(cfg, ctx, "fig6")
    grid = checkpoints(cfg)
    curves = {p.label: stack(res, p.label, "norm_pf") for p in cfg.policies}
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)",
                f"Fig. 6: misleading sample order ({cfg.runs} runs)", out / "fig6_worst_case.png",
                ref=0.97)
    rows = [[k, pulls_to_mean_within(grid, v), _final(v)[1]] for k, v in curves.items()]
    _write_csv(out / "fig6_worst_case.csv", ["policy", "mean_curve_pulls", "final_norm_pf"], rows)
    lines = ["## Fig. 6: worst case", "",
             f"The first {cfg.play_samples} samples of each of the top {cfg.n_grasps // 2} "
             "grasps are replayed failures first, those of the bottom half successes first "
             "(row sums unchanged); later pulls are live samples.", "",
             "![Fig. 6](fig6_worst_case.png)", "", "| policy | pulls to 3% (mean curve) | "
             "final norm. P_F |", "|---|---|---|"]
    lines += [f"| {r[0]} | {_fmt_pulls(r[1])} | {r[2]:.3f} |" for r in rows]
    return "\n".join(lines + [""])


def exp_table1(ctx) -> str:
    """Table I: Thompson sampling's pulls to 3% at low, medium, high uncertainty."""
    base, out = ctx["study"], ctx["out"]
    ts = (PolicySpec("thompson", "thompson"),)
    rows, md = [], []
    for param, levels in TABLE1_LEVELS.items():
        found = []
        for lvl, value in zip(("low", "medium", "high"), levels, strict=True):
            cfg = replace(base, runs=ctx["table1_runs"], horizon=ctx["table1_horizon"],
                          policies=ts, uncertainty=((param, value),))
            res = _cached_study(cfg, ctx, f"table1_{param}_{lvl}")
            curve = stack(res, "thompson", "norm_pf")
            t = pulls_to_mean_within(checkpoints(cfg), curve)
            found.append(t)
            rows.append([param, lvl, value, t, float(curve[:, -1].mean())])
        paper = PAPER_TABLE1[param]
        md.append(f"| {param} | " + " | ".join(
            f"{v} → {_fmt_pulls(t)}" for v, t in zip(levels, found, strict=True))
                  + f" | {paper[0]} / {paper[1]} / {paper[2]} |")
    _write_csv(out / "table1.csv", ["parameter", "level", "value", "pulls_to_3pct",
                                    "final_norm_pf"], rows)
    cfg = replace(base, runs=ctx["table1_runs"], horizon=ctx["table1_horizon"])
    return "\n".join([
        "## Table I: Thompson sampling under low, medium and high uncertainty", "",
        f"Pulls until the mean normalised P_F stays within 3% ({cfg.runs} runs per cell, "
        f"horizon {cfg.horizon:,}; the other parameters at their defaults).", "",
        "| parameter | low | medium | high | paper (low / medium / high) |",
        "|---|---|---|---|---|", *md, ""])


def exp_timing(ctx) -> str:
    """Time per iteration, split into decision time and sampling time (live sampler)."""
    from mabgrasp.planner import Planner, build_stopping

    base = ctx["study"]
    n = ctx["timing_pulls"]
    run = prepare_run(replace(base, truth_samples=1, refine_arms=0, play_samples=1), 0)
    problem = run["problem"]
    rows, md = [], []
    for spec in [p for p in base.policies if p.name in ("uniform", "pruning", "thompson",
                                                         "gittins")]:
        sampler = problem.sampler(1)
        sampler.pull(np.arange(problem.n_arms), np.zeros(problem.n_arms, np.int64))
        # Sequential timing: one pull per decision for every policy, as in the paper.
        planner = Planner(_OnePerCall(sampler), spec.make(), build_stopping(n), seed=1,
                          check_every=n)
        r = planner.run()
        dec, smp = 1e3 * r.decision_s / r.pulls, 1e3 * r.sampling_s / r.pulls
        paper = PAPER_MS_PER_ITER.get(spec.name, "")
        rows.append([spec.label, dec, smp, dec + smp, paper])
        md.append(f"| {spec.label} | {dec:.4f} | {smp:.4f} | {dec + smp:.4f} | "
                  f"{paper} (≈30 sampling) | {paper / (dec + smp):,.0f}× |" if paper else "")
    _write_csv(ctx["out"] / "timing.csv", ["policy", "decision_ms", "sampling_ms", "total_ms",
                                           "paper_ms"], rows)
    return "\n".join([
        "## Time per iteration", "",
        f"One pull per iteration, {n:,} iterations, K = {problem.n_arms}, live sampler "
        "(shape grids sampled on first use and cached), on this machine (2 cores, one used).",
        "", "| policy | decision ms | sampling ms | total ms | paper ms | speed-up |",
        "|---|---|---|---|---|---|", *[m for m in md if m], ""])


class _OnePerCall:
    """Wraps a source so that uniform/pruning also pull one arm per call."""

    def __init__(self, source):
        self.source = source
        self.n_arms = source.n_arms

    def pull(self, arms, pulls):
        out = np.empty(len(arms), np.uint8)
        for i in range(len(arms)):
            out[i : i + 1] = self.source.pull(arms[i : i + 1], pulls[i : i + 1])
        return out


def exp_distributed(ctx) -> str:
    """Convergence of the distributed schemes, in pulls and in wall-clock seconds."""
    from mabgrasp.distributed import plan_distributed, ray_session
    from mabgrasp.planner import Planner, build_stopping

    base, out = ctx["study"], ctx["out"]
    horizon = min(base.horizon, 20_000)
    runs = ctx["dist_runs"]
    curves = {"serial thompson": [], "split M=2": [], "batch M=8": []}
    walls = {k: [] for k in curves}
    grid = np.arange(base.check_every, horizon + 1, base.check_every)
    all_results = []
    # One Ray start-up for every plan (it costs 5-11 s here).
    with ray_session(num_cpus=2):
        for i in range(runs):
            run = prepare_run(base, i)
            r = Planner(run["source"], "thompson", build_stopping(horizon), seed=i,
                        check_every=base.check_every).run()
            results = {"serial thompson": r}
            for label, scheme, m in (("split M=2", "split", 2), ("batch M=8", "batch", 8)):
                results[label] = plan_distributed(run["source"], "thompson", scheme=scheme,
                                                  workers=2, arms_per_round=m,
                                                  max_pulls=horizon, seed=i)
            all_results.append((run["truth"], results))
    for truth, results in all_results:
        for k, res in results.items():
            tr = res.trace
            idx = np.minimum(np.searchsorted(tr["pulls"], grid), len(tr["pulls"]) - 1)
            curves[k].append(truth[tr["best"][idx]] / truth.max())
            walls[k].append(tr["wall_s"][idx])
    curves = {k: np.stack(v) for k, v in curves.items()}
    walls = {k: np.stack(v).mean(axis=0) for k, v in walls.items()}
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)", "Distributed schemes (pulls)",
                out / "distributed_pulls.png", ref=0.97)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for k, arr in curves.items():
        ax.plot(walls[k], arr.mean(axis=0), label=k)
    ax.set_xlabel("wall-clock seconds")
    ax.set_ylabel("P_F(chosen) / P_F(best)")
    ax.axhline(0.97, color="k", lw=0.8, ls=":")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, out / "distributed_wall.png")
    rows = [[k, pulls_to_mean_within(grid, v), float(walls[k][-1])] for k, v in curves.items()]
    _write_csv(out / "distributed.csv", ["scheme", "pulls_to_3pct", "wall_s_at_horizon"], rows)
    md = [f"| {r[0]} | {_fmt_pulls(r[1])} | {r[2]:.2f} |" for r in rows]
    return "\n".join(["## Distributed schemes", "", f"{runs} runs, horizon {horizon:,}, 2 workers.",
                      "", "![pulls](distributed_pulls.png) ![wall](distributed_wall.png)", "",
                      "| scheme | pulls to 3% | wall s at horizon |", "|---|---|---|", *md, ""])


_RUNNERS = {"fig1": exp_fig1, "fig4": exp_fig4, "fig5": exp_fig5, "fig6": exp_fig6,
            "table1": exp_table1, "timing": exp_timing, "distributed": exp_distributed}


def run_experiments(names, *, quick: bool = False, dataset: str | None = None,
                    out: str | Path | None = None, seed: int = 0, progress: bool = True,
                    processes: int | None = None) -> Path:
    """Run the named experiments and write their report; returns the report path."""
    out_dir = ensure_dir(out or ("experiments/quick" if quick else "experiments/out"))
    names = list(_RUNNERS) if "all" in names else list(names)
    sections, timings = [], {}
    with StudyPool(processes) as pool:
        ctx = {"out": out_dir, "progress": progress, "pool": pool,
               **settings(quick, dataset, seed)}
        for name in names:
            t = time.perf_counter()
            sections.append(_RUNNERS[name](ctx))
            timings[name] = round(time.perf_counter() - t, 1)
    cfg = ctx["study"]
    header = [
        f"# mabgrasp reproduction of Laskey et al. ({'quick' if quick else 'full'} mode)", "",
        f"Generated by `mabgrasp experiment {' '.join(names)}{' --quick' if quick else ''}"
        f"{' --dataset ' + str(dataset) if dataset else ''} --seed {seed}`; "
        f"seconds per experiment: {json.dumps(timings)}.", "",
    ]
    report = out_dir / ("report.md" if "all" in names or len(names) > 1 else f"{names[0]}.md")
    atomic_write_text(report, "\n".join(header + sections))
    atomic_write_text(out_dir / f"config_{'_'.join(names)}.json",
                      json.dumps({"study": cfg.key(), "timings_s": timings}, indent=1))
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="mabgrasp experiment",
                                     description="Reproduce the paper's experiments.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    return run_from_args(args)


def add_arguments(p) -> None:
    p.add_argument("name", nargs="+", choices=EXPERIMENTS)
    p.add_argument("--quick", action="store_true", help="few objects, fewer pulls (~2 min)")
    p.add_argument("--dataset", default=None,
                   help="folder of silhouettes, e.g. ../shared/data/kimia99 (default: built-ins)")
    p.add_argument("--out", default=None, help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--processes", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")


def run_from_args(args) -> int:
    report = run_experiments(args.name, quick=args.quick, dataset=args.dataset, out=args.out,
                             seed=args.seed, progress=not args.no_progress,
                             processes=args.processes)
    print(report)
    return 0
