"""The paper's figures: Fig. 1 (normalised P_F of the chosen grasp, with the
objects' P_F landscapes), Fig. 4 (confidence), Fig. 5 (chosen grasps) and
Fig. 6 (misleading sample order)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from mabgrasp.experiments.curves import (
    per_run_within,
    pulls_to_mean_below,
    pulls_to_mean_within,
    stack,
)
from mabgrasp.experiments.output import _curve_plot, _fmt_pulls, _write_csv
from mabgrasp.experiments.parallel import _cached_study
from mabgrasp.experiments.runs import checkpoints, run_problem
from mabgrasp.pictures import pyplot as _pyplot
from mabgrasp.pictures import save_figure

#: The paper's numbers, for the side-by-side tables.
PAPER_PULLS_3PCT = {"uniform": 40_000, "pruning": 20_000, "thompson": 4000, "gittins": 4000}


def _final(arr: np.ndarray) -> tuple[int, float]:
    """Last checkpoint every run reaches, and the mean there."""
    last = int(np.flatnonzero(~np.isnan(arr).any(axis=0))[-1])
    return last, float(arr[:, last].mean())


def _landscapes(res: list) -> list:
    """Per object: the best P_F and how many grasps lie within 3% and 10% of it."""
    from mabgrasp.experiments.replay import landscape

    return [r.get("landscape") or landscape(np.asarray(r["truth"])) for r in res]


def _landscape_md(res: list, lands: list, out: Path, name: str) -> list:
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
    lands = _landscapes(res)
    lines += _landscape_md(res, lands, out, "landscape")
    lines += _why_md(res, lands, grid, curves)
    return "\n".join(lines)


def _why_md(res: list, lands: list, grid: np.ndarray, curves: dict, at: int = 5000) -> list:
    """Which objects keep the mean curve from the 3% line at ``at`` pulls, and
    their landscapes (the objects within 3% then against those that are not)."""
    if at > grid[-1]:
        return []
    col = int(np.searchsorted(grid, at))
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
    for ax, r in zip(axes, res[:n], strict=False):
        _, problem = run_problem(cfg, r["index"])
        truth = np.asarray(r["truth"])
        arms = [int(np.argmax(truth))] + [int(r["policies"][p.label]["best"][col])
                                         for p in cfg.policies]
        problem.draw(ax, arms, [f"{lab}: {truth[arm]:.2f}"
                                for arm, lab in zip(arms, labels, strict=True)])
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
