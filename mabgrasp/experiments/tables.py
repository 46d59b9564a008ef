"""Table I: Thompson sampling under low, medium and high uncertainty, two readings.

Reading 1 (the paper's text): pulls until the mean normalised P_F stays within
3%. Reading 2 (the code's, ``analyze_final_regret_sensitive.m``): pulls until
the mean absolute simple regret, ``max P_F - P_F(chosen)``, stays <= 1e-3.
The cells are :func:`mabgrasp.experiments.setups.table1_cells`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mabgrasp.experiments.curves import pulls_to_mean_below, pulls_to_mean_within
from mabgrasp.experiments.parallel import map_runs, run_study
from mabgrasp.experiments.runs import checkpoints
from mabgrasp.experiments.setups import table1_cells
from mabgrasp.experiments.study import PolicySpec

_TS = (PolicySpec("thompson", "thompson"),)


def _sweep_shared(cfg, cells, ctx) -> list:
    """Per run, every cell on the object's one problem (:func:`run_sweep_shared`)."""
    from mabgrasp.experiments.shared_runs import run_sweep_shared

    jobs = [(cfg, i, cells) for i in range(cfg.runs)]
    base = repr((replace(cfg, runs=1).key(), cells))
    keys = [f"{base}|{i}" for i in range(cfg.runs)]
    return map_runs(ctx["pool"], run_sweep_shared, jobs, keys, run_dir=ctx["out"] / ".runs",
                    progress=ctx["progress"], desc="table1")


def _cell_arrays(per_run: list) -> tuple:
    """``(norm_pf, regret)`` curves ``(runs, T)`` and the landscapes of one cell."""
    norm = np.stack([c["policies"]["thompson"]["norm_pf"] for c in per_run])
    if "regret" in per_run[0]["policies"]["thompson"]:
        regret = np.stack([c["policies"]["thompson"]["regret"] for c in per_run])
    else:
        regret = np.stack([np.asarray(c["truth"]).max()
                           - np.asarray(c["truth"])[c["policies"]["thompson"]["best"]]
                           for c in per_run])
    lands = []
    for c in per_run:
        if "landscape" in c:
            lands.append(c["landscape"])
        else:
            from mabgrasp.experiments.replay import landscape

            lands.append(landscape(np.asarray(c["truth"])))
    return norm, regret, lands


def table1(ctx, cached, write_csv, fmt_pulls) -> str:
    """Run (or load) every cell and write ``table1.csv`` and the report section.

    Parameters
    ----------
    ctx : dict
        The experiments' context (``study``, ``out``, ``pool``, ``progress``, sizes).
    cached : callable
        ``cached(key, ctx, name, compute)``, the experiments' result cache.
    write_csv, fmt_pulls : callable
        The report's CSV writer and pull formatter.
    """
    base, out = ctx["study"], ctx["out"]
    cfg = replace(base, runs=ctx["table1_runs"], horizon=ctx["table1_horizon"], policies=_TS,
                  fresh_top=0)
    cells = table1_cells(cfg.protocol)
    grid = checkpoints(cfg)
    if cfg.shared_table:
        runs = cached(repr((cfg.key(), cells)), ctx, "table1",
                      lambda: _sweep_shared(cfg, cells, ctx))
        per_cell = [[r["cells"][j] for r in runs] for j in range(len(cells))]
    else:
        per_cell = []
        for cell in cells:
            c = replace(cfg, uncertainty=cell.overrides)
            name = f"table1_{cell.param.split()[0]}_{cell.level}"
            per_cell.append(cached(c.key(), ctx, name, lambda c=c, name=name: run_study(
                c, progress=ctx["progress"], desc=name, pool=ctx["pool"],
                run_dir=ctx["out"] / ".runs")))
    rows, md = [], []
    for cell, per_run in zip(cells, per_cell, strict=True):
        norm, regret, lands = _cell_arrays(per_run)
        t3 = pulls_to_mean_within(grid, norm)
        tr = pulls_to_mean_below(grid, regret)
        best = float(np.mean([d["best"] for d in lands]))
        w3 = float(np.median([d["within_3pct"] for d in lands]))
        rows.append([cell.param, cell.level, cell.value, t3, tr, float(norm[:, -1].mean()),
                     float(regret[:, -1].mean()), best, w3, cell.paper or ""])
        md.append(f"| {cell.param} | {cell.level} | {cell.value:g} | {fmt_pulls(t3)} | "
                  f"{fmt_pulls(tr)} | {norm[:, -1].mean():.3f} | {best:.3f} | {w3:.0f} | "
                  f"{cell.paper if cell.paper else '—'} |")
    write_csv(out / "table1.csv", ["parameter", "level", "value", "pulls_to_3pct",
                                   "pulls_to_regret_1e-3", "final_norm_pf", "final_regret",
                                   "best_pf", "median_within_3pct", "paper"], rows)
    if cfg.shared_table:
        how = ("Values as the code swept them: rotation and translation are **variances** "
               "(rad², cells²), friction is the width w of μ ~ 0.5 + w·U(0, 1); translation "
               "i·I for i = 1, 4, 8 is the code's (rotation variance 0.01, w = 0.05), and the "
               "text's {3, 12, 24}, which the code never ran, are read as variances too.")
    else:
        how = ("Values as the text states them, as standard deviations (σφ rad, σt cells, "
               "σμ), the other parameters at the stated defaults.")
    inf_note = ("" if all(math.isfinite(r[3]) for r in rows) else
                " *not reached*: the mean curve is not within the bound at the horizon.")
    return "\n".join([
        f"## Table I: Thompson sampling under low, medium and high uncertainty "
        f"(`{cfg.protocol}`)", "",
        f"{cfg.runs} runs per cell (the same objects in every cell), horizon "
        f"{cfg.horizon:,}. {how} Two readings: pulls until the mean normalised P_F stays "
        "within 3%, and pulls until the mean absolute simple regret stays ≤ 1e-3 (the "
        f"code's criterion).{inf_note}", "",
        "| parameter | level | value | pulls to 3% | pulls to regret ≤ 1e-3 | final norm. P_F "
        "| mean best P_F | median grasps within 3% | paper |",
        "|---|---|---|---|---|---|---|---|---|", *md, ""])
