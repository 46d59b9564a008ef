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
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.experiments.common import (
    StudyConfig,
    StudyPool,
    atomic_write_text,
    checkpoints,
    ensure_dir,
    original_policies,
    paper_policies,
    per_run_within,
    prepare_run,
    pulls_to_mean_within,
    run_problem,
    run_study,
    stack,
)
from mabgrasp.experiments.setups import PROTOCOLS, check_protocol
from mabgrasp.plotting import _pyplot, save_figure

#: The paper's numbers, for the side-by-side tables.
PAPER_PULLS_3PCT = {"uniform": 40_000, "pruning": 20_000, "thompson": 4000, "gittins": 4000}
PAPER_MS_PER_ITER = {"uniform": 31.6, "pruning": 31.2, "thompson": 30.4, "gittins": 30.2}

EXPERIMENTS = ("fig1", "fig4", "fig5", "fig6", "table1", "timing", "distributed", "all")


def settings(quick: bool, dataset: str | None, seed: int, protocol: str = "original") -> dict:
    """Sizes of every experiment, full or ``--quick``, under ``protocol``.

    The sampling, truth, horizon, initial pulls and pruning period come from
    :func:`mabgrasp.protocols.get_protocol`; ``--quick`` shrinks only the number
    of objects, K and the horizon.
    """
    from mabgrasp.protocols import get_protocol

    proto = get_protocol(protocol)
    ex, sm, tr = proto.experiment, proto.sampling, proto.truth
    common = {"dataset": dataset, "seed": seed, "protocol": proto.name,
              "init_pulls": ex.init_pulls, "truth_samples": tr.fresh_samples,
              "refine_arms": tr.refine_arms, "refine_samples": tr.refine_samples,
              "play_samples": sm.play_samples}
    prune = (("period", ex.prune_period), ("fraction", ex.prune_fraction))
    if sm.table_samples:
        # The code's sampling: a shared table, the same horizon for every policy.
        common.update(shared_table=True, table_samples=sm.table_samples,
                      policies=original_policies(prune))
        if quick:
            base = StudyConfig(runs=3, n_grasps=200, horizon=4000, check_every=100,
                               fresh_top=20, **common)
            return {"study": base, "table1_runs": 2, "table1_horizon": 3000, "fig6_runs": 2,
                    "timing_pulls": 1000, "dist_runs": 1, "protocol": protocol}
        base = StudyConfig(runs=100, n_grasps=proto.problem.n_grasps, horizon=ex.horizon,
                           check_every=100, fresh_top=100, **common)
        return {"study": base, "table1_runs": 10, "table1_horizon": ex.horizon, "fig6_runs": 20,
                "timing_pulls": 5000, "dist_runs": 3, "protocol": protocol}
    if quick:
        common.update(truth_samples=200, refine_arms=8, refine_samples=800, play_samples=100)
        base = StudyConfig(runs=3, n_grasps=200, horizon=4000, check_every=100,
                           policies=paper_policies((0.98, 0.99), prune=prune), **common)
        return {"study": base, "table1_runs": 2, "table1_horizon": 3000, "fig6_runs": 2,
                "timing_pulls": 1000, "dist_runs": 1, "protocol": protocol}
    # Live sampling past the replayed table makes the adaptive policies' deep
    # pulls expensive: they stop at 15,000, and 50 objects (not 100) keep both
    # protocols' reproduction near its time budget.
    base = StudyConfig(runs=50, n_grasps=proto.problem.n_grasps, horizon=ex.horizon,
                       check_every=200, **common,
                       policies=paper_policies((0.98, 0.99), adaptive_horizon=15_000,
                                               prune=prune))
    return {"study": base, "table1_runs": 10, "table1_horizon": 15_000, "fig6_runs": 10,
            "timing_pulls": 5000, "dist_runs": 3, "protocol": protocol}


def study_job(cfg: StudyConfig):
    """The work of one run of ``cfg`` (shared table or hybrid replay)."""
    if cfg.shared_table:
        from mabgrasp.experiments.shared_runs import run_one_shared

        return run_one_shared
    return None


def _cached(key: str, ctx: dict, name: str, compute):
    """``compute()``'s results from ``out/.name.pkl`` if made under ``key``, else computed
    and stored (the cache is the experiments' own output, never user input)."""
    path = ctx["out"] / f".{name}.pkl"
    if path.exists():
        try:
            with open(path, "rb") as f:
                stored, results = pickle.load(f)
            if stored == key:
                return results
        except (OSError, pickle.UnpicklingError, EOFError, ValueError):
            pass
    results = compute()
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump((key, results), f)
    tmp.replace(path)
    return results


def _cached_study(cfg: StudyConfig, ctx: dict, name: str) -> list:
    """The study's results from ``out/.name.pkl`` if made with this config, else run."""
    return _cached(cfg.key(), ctx, name, lambda: run_study(
        cfg, progress=ctx["progress"], desc=name, pool=ctx["pool"], job=study_job(cfg),
        run_dir=ctx["out"] / ".runs"))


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


def _landscapes(res: list) -> list:
    """Per object: the best P_F and how many grasps lie within 3% and 10% of it."""
    from mabgrasp.experiments.replay import landscape

    return [r.get("landscape") or landscape(np.asarray(r["truth"])) for r in res]


def _landscape_md(res: list, out: Path, name: str) -> list:
    lands = _landscapes(res)
    rows = [[Path(r["spec"]).stem, f"{d['best']:.4f}", d["within_3pct"], d["within_10pct"]]
            for r, d in zip(res, lands, strict=True)]
    _write_csv(out / f"{name}.csv", ["object", "best_pf", "within_3pct", "within_10pct"], rows)
    best = np.array([d["best"] for d in lands])
    w3 = np.array([d["within_3pct"] for d in lands])
    w10 = np.array([d["within_10pct"] for d in lands])
    return [f"P_F landscape over the {len(res)} objects (`{name}.csv`): best P_F mean "
            f"{best.mean():.3f} (min {best.min():.3f}, max {best.max():.3f}); grasps within 3% "
            f"of the best: median {np.median(w3):.0f} (min {w3.min()}, max {w3.max()}); "
            f"within 10%: median {np.median(w10):.0f} (min {w10.min()}, max {w10.max()}).", ""]


def exp_fig1(ctx) -> str:
    """Fig. 1: normalised P_F of the chosen grasp against pulls, and pulls to 3%."""
    from mabgrasp.experiments.common import pulls_to_mean_below

    cfg, out = ctx["study"], ctx["out"]
    res = _cached_study(cfg, ctx, "study")
    grid = checkpoints(cfg)
    curves = {p.label: stack(res, p.label, "norm_pf") for p in cfg.policies}
    title = f"Fig. 1 ({cfg.protocol}): {cfg.runs} runs, K={cfg.n_grasps} (mean ± s.e.)"
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)", title,
                out / "fig1_normalized_pf.png", ref=0.97)
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)", title + ", log pulls",
                out / "fig1_normalized_pf_logx.png", ref=0.97, logx=True)
    shared = cfg.shared_table
    fresh = {p.label: stack(res, p.label, "norm_pf_fresh") for p in cfg.policies} \
        if shared and cfg.fresh_top else {}
    regret = {p.label: stack(res, p.label, "regret") for p in cfg.policies} if shared else {}
    if fresh:
        _curve_plot(grid, fresh, "fresh P_F(chosen) / fresh P_F(best)",
                    f"Fig. 1 ({cfg.protocol}) judged on fresh samples",
                    out / "fig1_normalized_pf_fresh.png", ref=0.97)
    rows, table, found = [], [], {}
    for label, arr in curves.items():
        mean_t = pulls_to_mean_within(grid, arr)
        found[label] = mean_t
        per = per_run_within(grid, arr)
        fin = per[np.isfinite(per)]
        paper = PAPER_PULLS_3PCT.get(label.split()[0], "")
        last, final = _final(arr)
        fresh_t = pulls_to_mean_within(grid, fresh[label]) if fresh else math.nan
        fresh_final = _final(fresh[label])[1] if fresh else math.nan
        reg_t = pulls_to_mean_below(grid, regret[label]) if regret else math.nan
        ended = [r["policies"][label].get("ended_at") for r in res]
        ended = [e for e in ended if e is not None]
        end_txt = (f"{len(ended)}/{len(res)} (median {int(np.median(ended)):,})" if ended
                   else f"0/{len(res)}")
        rows.append([label, mean_t, float(np.median(per)) if fin.size else math.inf,
                     int(fin.size), arr.shape[0], int(grid[last]), final, fresh_t, fresh_final,
                     reg_t, len(ended), paper])
        extra = (f" {_fmt_pulls(fresh_t)} | {fresh_final:.3f} | {_fmt_pulls(reg_t)} | "
                 f"{end_txt} |" if shared else "")
        table.append(f"| {label} | {_fmt_pulls(mean_t)} | "
                     f"{_fmt_pulls(float(np.median(per)))} | {fin.size}/{arr.shape[0]} | "
                     f"{int(grid[last]):,} | {final:.3f} |{extra} {paper if paper else '—'} |")
    _write_csv(out / "fig1_pulls_to_3pct.csv",
               ["policy", "mean_curve_pulls", "median_run_pulls", "runs_settled", "runs",
                "horizon", "final_norm_pf", "fresh_mean_curve_pulls", "fresh_final_norm_pf",
                "regret_1e-3_pulls", "runs_ended_early", "paper"], rows)
    np.savez_compressed(out / "fig1_curves.npz", grid=grid,
                        **{k.replace(" ", "_"): v for k, v in curves.items()})
    best = float(np.mean([r["truth_best"] for r in res]))
    if shared:
        setting = (f"ground truth (S + 1)/(N + 2) on the same {cfg.table_samples}-sample table "
                   f"the policies replay (as the code), mean best P_F {best:.3f}; every arm "
                   f"pulled {cfg.init_pulls}× first, counted in t; horizon {cfg.horizon:,} for "
                   "every policy")
        head = ("| policy | mean curve | median run | runs settled | horizon | final norm. P_F "
                "| fresh truth: mean curve | fresh final | mean regret ≤ 1e-3 | runs ended "
                "(arm out of samples) | paper |")
        sep = "|---|---|---|---|---|---|---|---|---|---|---|"
    else:
        truth_se = float(np.mean([r["truth_se_best"] for r in res]))
        setting = (f"ground truth from {cfg.truth_samples} fresh brute-force samples per "
                   f"grasp, the {cfg.refine_arms} leading grasps re-estimated from "
                   f"{cfg.refine_samples} more (mean best P_F {best:.3f}, its standard error "
                   f"{truth_se:.4f})")
        head = ("| policy | mean curve | median run | runs settled | horizon | final norm. P_F "
                "| paper |")
        sep = "|---|---|---|---|---|---|---|"
    lines = [
        f"## Fig. 1: normalised P_F of the chosen grasp (`{cfg.protocol}`)", "",
        f"{cfg.runs} runs, each on an object drawn at random from "
        f"{'the built-in shapes' if cfg.dataset is None else cfg.dataset}; K = {cfg.n_grasps}; "
        f"{setting}.", "",
        "![Fig. 1](fig1_normalized_pf.png)", "",
        "Pulls until within 3% of the best grasp: *mean curve* is the first t after which the "
        "mean normalised P_F stays >= 0.97 (how the paper reads Fig. 1); *median run* is the "
        "median over runs of the t after which that run stays within 3%.", "",
        head, sep, *table, ""]
    ts, un = found.get("thompson", math.inf), found.get("uniform", math.inf)
    if math.isfinite(ts):
        ratio = (f"{un / ts:.1f}×" if math.isfinite(un) else
                 f"> {grid[-1] / ts:.1f}× (uniform not reached at {int(grid[-1]):,})")
        lines += [f"Uniform / Thompson pulls to 3%: {ratio}. Best-arm policies and UCB against "
                  "Thompson (pulls to 3%, ratio to Thompson's): " + "; ".join(
                      f"{k} {_fmt_pulls(v)} ({v / ts:.2f}×)" if math.isfinite(v)
                      else f"{k} not reached"
                      for k, v in found.items()
                      if k in ("ttts", "bayes-ucb", "kl-lucb", "halving", "ucb")) + ".", ""]
    if shared:
        share = {p.label: np.mean([r["policies"][p.label]["top10_share"] for r in res])
                 for p in cfg.policies}
        lines += ["Share of all pulls spent on the 10 best grasps (the code's `top_10`), mean over "
                  "runs: " + "; ".join(f"{k} {v:.2f}" for k, v in share.items()) + ".", ""]
    if fresh:
        fb = np.array([r["fresh"]["best"] for r in res])
        tl = np.array([r["fresh"]["table_leader"] for r in res])
        tt = np.array([r["fresh"]["table_leader_on_table"] for r in res])
        lines += ["![Fig. 1, fresh truth](fig1_normalized_pf_fresh.png)", "",
                  f"Winner's curse: the table's best grasp has P_F {tt.mean():.4f} on the table "
                  f"and {tl.mean():.4f} on {cfg.table_samples} fresh samples (mean over objects); "
                  f"the best of the {cfg.fresh_top} table leaders on fresh samples "
                  f"{fb.mean():.4f}.", ""]
    lines += _landscape_md(res, out, "landscape")
    lines += _why_md(res, grid, curves)
    return "\n".join(lines)


def _why_md(res: list, grid: np.ndarray, curves: dict, at: int = 5000) -> list:
    """Which objects keep the mean curve from the 3% line at ``at`` pulls, and
    their landscapes (the objects within 3% then against those that are not)."""
    if at > grid[-1]:
        return []
    col = int(np.searchsorted(grid, at))
    lands = _landscapes(res)
    best = np.array([d["best"] for d in lands])
    w3 = np.array([d["within_3pct"] for d in lands])
    w10 = np.array([d["within_10pct"] for d in lands])
    lines = [f"Objects within 3% at {at:,} pulls against those not, per policy (mean best "
             "P_F; median grasps within 3% / 10% of the best; mean normalised P_F of the "
             "objects not within 3%):", "",
             "| policy | within 3% | best P_F | near-best 3% / 10% | not within 3% | best P_F "
             "| near-best 3% / 10% | their norm. P_F |", "|---|---|---|---|---|---|---|---|"]
    for label, arr in curves.items():
        ok = arr[:, col] >= 0.97
        if not (~ok).any() or not ok.any():
            continue
        lines.append(
            f"| {label} | {ok.sum()} | {best[ok].mean():.3f} | {np.median(w3[ok]):.0f} / "
            f"{np.median(w10[ok]):.0f} | {(~ok).sum()} | {best[~ok].mean():.3f} | "
            f"{np.median(w3[~ok]):.0f} / {np.median(w10[~ok]):.0f} | "
            f"{arr[~ok, col].mean():.3f} |")
    hi = best >= 0.9
    if hi.any() and (~hi).any():
        lines += ["", f"Pulls to 3% (mean curve) on the {hi.sum()} objects whose best P_F is "
                  f">= 0.9 against the {(~hi).sum()} below: " + "; ".join(
                      f"{k} {_fmt_pulls(pulls_to_mean_within(grid, v[hi]))} / "
                      f"{_fmt_pulls(pulls_to_mean_within(grid, v[~hi]))}"
                      for k, v in curves.items()) + "."]
    return lines + [""]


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
    lines = [f"## Fig. 4: width of the chosen grasp's 95% interval (`{cfg.protocol}`)", "",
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
        _, problem = run_problem(cfg, r["index"])
        truth = np.asarray(r["truth"])
        draw_blur(ax, problem.gpis)
        arms = [int(np.argmax(truth))] + [int(r["policies"][p.label]["best"][col])
                                         for p in cfg.policies]
        for i, (arm, lab) in enumerate(zip(arms, labels, strict=True)):
            draw_grasp(ax, grasp_geometry(problem, arm), colors[i % len(colors)],
                       f"{lab}: {truth[arm]:.2f}")
        ax.legend(fontsize=6, loc="lower left", framealpha=0.8)
        ax.set_title(f"{Path(r['spec']).stem} (true P_F after {t_at:,} pulls)", fontsize=8)
    save_figure(fig, out / "fig5_grasps.png")
    return "\n".join([f"## Fig. 5: chosen grasps on GPIS-Blur (`{cfg.protocol}`)", "",
                      f"The grasp each method holds after {t_at:,} pulls, and the brute-force "
                      "best, on the first three objects; legends give the true P_F.", "",
                      "![Fig. 5](fig5_grasps.png)", ""])


def exp_fig6(ctx) -> str:
    """Fig. 6: the worst case, samples replayed in a misleading order."""
    base, out = ctx["study"], ctx["out"]
    keep = ("uniform", "pruning", "thompson", "gittins 0.98", "ttts", "kl-lucb")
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
    if cfg.shared_table:
        how = (f"The whole {cfg.table_samples}-sample table is sorted (as the code's "
               f"`adverserial_sort.m`): the top {cfg.n_grasps // 2} grasps see their failures "
               "first, the bottom half their successes first (row sums unchanged).")
    else:
        how = (f"The first {cfg.play_samples} samples of each of the top {cfg.n_grasps // 2} "
               "grasps are replayed failures first, those of the bottom half successes first "
               "(row sums unchanged); later pulls are live samples.")
    lines = [f"## Fig. 6: worst case (`{cfg.protocol}`)", "", how, "",
             "![Fig. 6](fig6_worst_case.png)", "", "| policy | pulls to 3% (mean curve) | "
             "final norm. P_F |", "|---|---|---|"]
    lines += [f"| {r[0]} | {_fmt_pulls(r[1])} | {r[2]:.3f} |" for r in rows]
    return "\n".join(lines + [""])


def exp_table1(ctx) -> str:
    """Table I: Thompson sampling's pulls to 3% at low, medium, high uncertainty."""
    from mabgrasp.experiments.tables import table1

    return table1(ctx, _cached, _write_csv, _fmt_pulls)


def exp_timing(ctx) -> str:
    """Time per iteration, split into decision time and sampling time (live sampler)."""
    from mabgrasp.planner import Planner, build_stopping

    base = ctx["study"]
    n = ctx["timing_pulls"]
    _, problem = run_problem(base, 0)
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
        f"## Time per iteration (`{base.protocol}`)", "",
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
    def compute() -> list:
        out = []
        # One Ray start-up for every plan (it costs 5-11 s here).
        with ray_session(num_cpus=2):
            for i in range(runs):
                run = _distributed_run(base, i)
                r = Planner(run["source"], "thompson", build_stopping(horizon), seed=i,
                            check_every=base.check_every).run()
                results = {"serial thompson": r}
                for label, scheme, m in (("split M=2", "split", 2), ("batch M=8", "batch", 8)):
                    results[label] = plan_distributed(run["source"], "thompson", scheme=scheme,
                                                      workers=2, arms_per_round=m,
                                                      max_pulls=horizon, seed=i)
                out.append((run["truth"], results))
        return out

    all_results = _cached(repr((base.key(), runs, horizon)), ctx, "distributed", compute)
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
    note = (" The shared table is replayed and an arm that has used its column is sampled live "
            "after it (same law; a distributed run cannot end early), truth on the table."
            if base.shared_table else "")
    return "\n".join([f"## Distributed schemes (`{base.protocol}`)", "",
                      f"{runs} runs, horizon {horizon:,}, 2 workers.{note}",
                      "", "![pulls](distributed_pulls.png) ![wall](distributed_wall.png)", "",
                      "| scheme | pulls to 3% | wall s at horizon |", "|---|---|---|", *md, ""])


def _distributed_run(cfg: StudyConfig, i: int) -> dict:
    """Source and truth of run ``i`` for the distributed schemes."""
    if not cfg.shared_table:
        return prepare_run(cfg, i)
    from mabgrasp.experiments.common import HybridSource, run_seed
    from mabgrasp.experiments.shared_runs import shared_table
    from mabgrasp.sampler import OutcomeTable

    _, problem = run_problem(cfg, i)
    sampler, outcomes, truth = shared_table(problem, cfg, run_seed(cfg, i))
    return {"source": HybridSource(OutcomeTable(outcomes=outcomes), sampler), "truth": truth}


_RUNNERS = {"fig1": exp_fig1, "fig4": exp_fig4, "fig5": exp_fig5, "fig6": exp_fig6,
            "table1": exp_table1, "timing": exp_timing, "distributed": exp_distributed}


def run_experiments(names, *, quick: bool = False, dataset: str | None = None,
                    out: str | Path | None = None, seed: int = 0, progress: bool = True,
                    processes: int | None = None, protocol: str = "original",
                    runs: int | None = None, table1_runs: int | None = None,
                    fig6_runs: int | None = None) -> Path:
    """Run the named experiments under ``protocol`` and write their report.

    Parameters
    ----------
    names : list of str
        From :data:`EXPERIMENTS` (``all``: every one).
    quick : bool
        Few objects and pulls (the suite's smoke test).
    dataset : str, optional
        Folder of silhouettes (default: the built-in shapes).
    out : str or Path, optional
        Output folder; default ``experiments/out/<protocol>`` (``experiments/quick/...``).
    seed : int
    progress : bool
    processes : int, optional
        Worker processes (default: the CPU count).
    protocol : {"original", "stated"}
        What the code did (default) or the paper's text taken literally.
    runs : int, optional
        Objects of the main study (default: 100 under ``original``, 50 under
        ``stated``, 3 with ``quick``); Table I and Fig. 6 use at most as many.
        Runs already computed (``out/.runs``) are reused.
    table1_runs, fig6_runs : int, optional
        Objects per Table I cell (default 10) and of Fig. 6 (default 20 / 10).

    Returns
    -------
    Path of the report (markdown).
    """
    check_protocol(protocol)
    out_dir = ensure_dir(out or Path("experiments/quick" if quick else "experiments/out")
                         / protocol)
    names = list(_RUNNERS) if "all" in names else list(names)
    sections, timings = [], {}
    with StudyPool(processes) as pool:
        ctx = {"out": out_dir, "progress": progress, "pool": pool,
               **settings(quick, dataset, seed, protocol)}
        if runs is not None:
            runs = check_int("runs", runs, 1)
            ctx["study"] = replace(ctx["study"], runs=runs)
            ctx["table1_runs"] = min(ctx["table1_runs"], runs)
            ctx["fig6_runs"] = min(ctx["fig6_runs"], runs)
        for name, v in (("table1_runs", table1_runs), ("fig6_runs", fig6_runs)):
            if v is not None:
                ctx[name] = check_int(name, v, 1)
        for name in names:
            t = time.perf_counter()
            sections.append(_RUNNERS[name](ctx))
            timings[name] = round(time.perf_counter() - t, 1)
    cfg = ctx["study"]
    header = [
        f"# mabgrasp reproduction of Laskey et al. ({'quick' if quick else 'full'} mode)", "",
        f"Generated by `mabgrasp experiment {' '.join(names)}{' --quick' if quick else ''}"
        f"{' --dataset ' + str(dataset) if dataset else ''} --protocol {protocol} "
        f"--seed {seed}`; "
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
    try:
        return run_from_args(args)
    except ConfigError as exc:
        print(f"mabgrasp: error: {exc}", file=sys.stderr)
        return 2


def add_arguments(p) -> None:
    p.add_argument("name", nargs="+", choices=EXPERIMENTS)
    p.add_argument("--quick", action="store_true", help="few objects, fewer pulls (~2 min)")
    p.add_argument("--dataset", default=None,
                   help="folder of silhouettes, e.g. ../shared/data/kimia99 (default: built-ins)")
    p.add_argument("--out", default=None, help="output folder")
    from mabgrasp.config_cli import protocol_name

    # Experiments default to the code's protocol: the one the paper's figures came from.
    p.add_argument("--protocol", type=protocol_name, default="original",
                   help=f"{' or '.join(PROTOCOLS)}: what the paper's code did (default) or "
                        "its text taken literally")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--runs", type=int, default=None,
                   help="objects of the main study (default 100 original, 50 stated)")
    p.add_argument("--table1-runs", type=int, default=None,
                   help="objects per Table I cell (default 10)")
    p.add_argument("--fig6-runs", type=int, default=None,
                   help="objects of Fig. 6 (default 20 original, 10 stated)")
    p.add_argument("--processes", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")


def run_from_args(args) -> int:
    report = run_experiments(args.name, quick=args.quick, dataset=args.dataset, out=args.out,
                             seed=args.seed, progress=not args.no_progress,
                             processes=args.processes, protocol=check_protocol(args.protocol),
                             runs=args.runs, table1_runs=args.table1_runs,
                             fig6_runs=args.fig6_runs)
    print(report)
    return 0
