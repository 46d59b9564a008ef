"""Side-by-side tables of the paper, ``original`` and ``stated`` (from the CSVs).

:func:`side_by_side` reads what ``mabgrasp experiment all --protocol P`` wrote
into ``out/original`` and ``out/stated`` and puts the numbers next to the
paper's, with the landscape statistics that explain the differences.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from mabgrasp.experiments.setups import PAPER_TABLE1

PAPER_FIG1 = {"uniform": "~40,000", "pruning": "~20,000", "thompson": "~4,000",
              "gittins 0.98": "~4,000"}


def _read(path: Path) -> list:
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def _pulls(v: str | None) -> str:
    if v in (None, ""):
        return "—"
    x = float(v)
    return f"{int(x):,}" if math.isfinite(x) else "not reached"


def _fig1(orig: Path, stated: Path) -> list:
    o = {r["policy"]: r for r in _read(orig / "fig1_pulls_to_3pct.csv")}
    s = {r["policy"]: r for r in _read(stated / "fig1_pulls_to_3pct.csv")}
    labels = list(o) + [k for k in s if k not in o]
    lines = ["| policy | paper | `original` (table truth) | `original` final | `original` "
             "(fresh truth) | `stated` | `stated` final (horizon) |",
             "|---|---|---|---|---|---|---|"]
    for k in labels:
        ro, rs = o.get(k, {}), s.get(k, {})
        fo = f"{float(ro['final_norm_pf']):.3f}" if ro else "—"
        fs = (f"{float(rs['final_norm_pf']):.3f} ({int(float(rs['horizon'])):,})" if rs
              else "—")
        lines.append(f"| {k} | {PAPER_FIG1.get(k, '—')} | {_pulls(ro.get('mean_curve_pulls'))} "
                     f"| {fo} | {_pulls(ro.get('fresh_mean_curve_pulls'))} | "
                     f"{_pulls(rs.get('mean_curve_pulls'))} | {fs} |")
    return lines


def _landscape(folder: Path) -> str:
    rows = _read(folder / "landscape.csv")
    if not rows:
        return "—"
    best = np.array([float(r["best_pf"]) for r in rows])
    w3 = np.array([int(r["within_3pct"]) for r in rows])
    w10 = np.array([int(r["within_10pct"]) for r in rows])
    return (f"best P_F {best.mean():.3f} (range {best.min():.2f}–{best.max():.2f}); grasps "
            f"within 3%: median {np.median(w3):.0f}; within 10%: median {np.median(w10):.0f}")


def _table1(orig: Path, stated: Path) -> list:
    o = _read(orig / "table1.csv")
    s = {(r["parameter"], r["level"]): r for r in _read(stated / "table1.csv")}
    lines = ["| parameter | level | paper | `original` value | `original` to 3% | `original` "
             "regret ≤ 1e-3 | `stated` value | `stated` to 3% |",
             "|---|---|---|---|---|---|---|---|"]
    levels = {"low": 0, "medium": 1, "high": 2}
    for r in o:
        base = r["parameter"].split()[0]
        paper = PAPER_TABLE1.get(base, ("—",) * 3)[levels[r["level"]]]
        rs = s.get((base, r["level"]), {})
        lines.append(f"| {r['parameter']} | {r['level']} | {paper:,} | {float(r['value']):g} | "
                     f"{_pulls(r['pulls_to_3pct'])} | {_pulls(r['pulls_to_regret_1e-3'])} | "
                     f"{rs.get('value', '—')} | {_pulls(rs.get('pulls_to_3pct'))} |")
    return lines


def side_by_side(orig: str | Path, stated: str | Path) -> str:
    """The comparison section of experiments/README.md (markdown)."""
    orig, stated = Path(orig), Path(stated)
    return "\n".join([
        "## Side by side: the paper, `original`, `stated`", "",
        "Pulls until the mean normalised P_F stays within 3% (Fig. 1), from "
        "`out/original/fig1_pulls_to_3pct.csv` and `out/stated/fig1_pulls_to_3pct.csv`:", "",
        *_fig1(orig, stated), "",
        f"P_F landscape, `original`: {_landscape(orig)}.  ",
        f"P_F landscape, `stated`: {_landscape(stated)}.", "",
        "Table I (Thompson sampling), from the two `table1.csv`:", "",
        *_table1(orig, stated), ""])
