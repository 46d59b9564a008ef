"""What the experiments write: folders, text and CSV files (atomically), the
curve plot, and pulls as the report prints them."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mabgrasp.pictures import pyplot as _pyplot
from mabgrasp.pictures import save_figure


def ensure_dir(path: str | Path) -> Path:
    p = Path(path)
    p.mkdir(parents=True, exist_ok=True)
    return p


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write a text file through a temporary file and a rename."""
    import tempfile

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)
    return path


def _write_csv(path: Path, header: list, rows: list) -> Path:
    lines = [",".join(header)] + [",".join(str(v) for v in r) for r in rows]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def _fmt_pulls(x: float) -> str:
    return "not reached" if not math.isfinite(x) else f"{int(x):,}"


#: Colours of the curves of one plot (matplotlib's "tab10"), then line styles: a
#: plot of up to 40 curves draws each in a pair of its own.
CURVE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                 "tab:pink", "tab:gray", "tab:olive", "tab:cyan")
CURVE_STYLES = ("-", "--", ":", "-.")


def curve_styles(n: int) -> list[tuple[str, str]]:
    """``(colour, line style)`` of ``n`` curves, all distinct up to 40 curves: the
    ten colours solid first, then dashed, dotted and dash-dotted."""
    k = len(CURVE_COLOURS)
    return [(CURVE_COLOURS[i % k], CURVE_STYLES[(i // k) % len(CURVE_STYLES)])
            for i in range(n)]


def _curve_plot(grid, curves: dict, ylabel: str, title: str, path: Path, *, ref=None,
                logx: bool = False) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (label, arr), (colour, style) in zip(curves.items(), curve_styles(len(curves)),
                                             strict=True):
        keep = ~np.isnan(arr).any(axis=0)
        g, a = grid[keep], arr[:, keep]
        mean = a.mean(axis=0)
        se = a.std(axis=0, ddof=1) / math.sqrt(a.shape[0]) if a.shape[0] > 1 else 0 * mean
        ax.plot(g, mean, label=label, lw=1.4, color=colour, ls=style)
        ax.fill_between(g, mean - se, mean + se, alpha=0.2, color=colour)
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
