"""Held-out tables of the correlated-rewards study (issue 15), for
``experiments/correlated.py --ablation N`` and ``--scales N``: Dex-Net's rule
against ``thompson-corr`` one difference at a time, the cap, and the kernel's
length scales, on runs of another study seed than the reported ones (model
selection never sees the runs it is judged on)."""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.experiments.curves import pulls_to_mean_within
from mabgrasp.experiments.study import StudyConfig


def _held_out_table(title: str, cfg: StudyConfig, runs: int, policies: dict, horizon: int,
                    check_every: int, pool, run_one) -> dict:
    """Pulls to 3% on the mean curve, mean normalised P_F at 2,000 and at the
    horizon, for ``policies`` on ``runs`` runs of ``cfg`` (held out: its seed);
    ``run_one`` is ``correlated._one`` (every policy on one run). Its ``us/pull``
    is the live fused loop's, decisions and the rewards evaluated in it, with
    the study's processes sharing the CPUs: not the policy cost of
    ``bench_policies.py``."""
    from tqdm.auto import tqdm

    jobs = [(cfg, i, policies, horizon, check_every, 0) for i in range(runs)]
    res = list(tqdm(pool.map(run_one, jobs), total=runs, desc=title, unit="run"))
    grid = np.arange(check_every, horizon + 1, check_every)
    print(f"\n-- {title}, {runs} held-out runs (study seed {cfg.seed}) --")
    print(f"{'policy':26s} {'to 3%':>6s} {'@2,000':>8s} {f'@{horizon:,}':>17s} {'us/pull':>8s}")
    table = {}
    for label in policies:
        curves = np.stack([r["policies"][label]["norm_pf"] for r in res])
        final = curves[:, -1]
        row = {"pulls_to_3pct": pulls_to_mean_within(grid, curves, 0.03),
               "at_2000": float(curves[:, np.searchsorted(grid, 2000)].mean()),
               "final": float(final.mean()),
               "final_se": float(final.std(ddof=1) / math.sqrt(len(final))),
               "decision_us": float(np.mean([r["policies"][label]["decision_us"]
                                             for r in res]))}
        table[label] = row
        print(f"  {label:24s} {row['pulls_to_3pct']:6.0f} {row['at_2000']:8.4f} "
              f"{row['final']:9.4f} +-{row['final_se']:.4f} {row['decision_us']:8.1f}")
    return table


def ablation(cfg: StudyConfig, runs: int, horizon: int, check_every: int, pool,
             run_one) -> dict:
    """Dex-Net's rule against ``thompson-corr`` one difference at a time (its
    cap, recommendation, periodic angle, tolerance), and caps, on held-out runs."""
    from mabgrasp.bandits.similarity import KernelConfig

    plain = KernelConfig(tol=0.01, periodic=False)
    policies = {
        "thompson": ("thompson", {}),
        "dexnet": ("dexnet", {}),
        "dexnet, angle periodic": ("dexnet", {"kernel": KernelConfig(tol=0.01)}),
        "dexnet, tol 0.05": ("dexnet", {"kernel": KernelConfig(periodic=False)}),
        "dexnet, mean": ("thompson-corr", {"kernel": plain, "cap": None}),
        "corr uncapped, lcb 0.5": ("thompson-corr", {"cap": None, "recommend": "lcb",
                                                     "level": 0.5}),
        "corr uncapped": ("thompson-corr", {"cap": None}),
        "corr cap 20, lcb 0.5": ("thompson-corr", {"cap": 20.0, "recommend": "lcb",
                                                   "level": 0.5}),
        **{f"corr cap {c:g}": ("thompson-corr", {"cap": c}) for c in (20.0, 60.0, 200.0, 1000.0)},
        "ttts-corr uncapped": ("ttts-corr", {"cap": None}),
        "ttts-corr cap 20": ("ttts-corr", {"cap": 20.0}),
    }
    return _held_out_table("ablation", cfg, runs, policies, horizon, check_every, pool,
                           run_one)


#: ``position`` -> (centre scales in cells, angle scales in radians) of :func:`scales`.
SCALES_GRID = {"center": ((1.0, 1.5, 2.5, 4.0), (0.1, 0.15, 0.25, 0.4)),
               "line": ((0.75, 1.0, 1.5, 2.5), (0.07, 0.1, 0.15, 0.25))}


def scales(cfg: StudyConfig, runs: int, horizon: int, check_every: int, pool,
           run_one, position: str = "center") -> dict:
    """``thompson-corr``'s kernel length scales (at its default cap) on held-out
    runs, ``c`` the kernel's ``position`` (``KernelConfig.position``)."""
    from mabgrasp.bandits.similarity import KernelConfig

    policies = {"thompson": ("thompson", {}), "dexnet": ("dexnet", {})}
    # Lines drop the offset along the axis, so their rows are ~3x longer at the
    # same scales: their grid reaches lower.
    grid = SCALES_GRID[position]
    for lc in grid[0]:
        for la in grid[1]:
            kernel = KernelConfig(center_scale=lc, angle_scale=la, position=position)
            policies[f"corr {position} lc={lc} la={la}"] = ("thompson-corr", {"kernel": kernel})
    return _held_out_table(f"length scales, {position}", cfg, runs, policies, horizon,
                           check_every, pool, run_one)


def _row(table: dict, position: str, lc: float, la: float) -> dict:
    # Tables written before the position entered the labels say "corr lc=...".
    return table.get(f"corr {position} lc={lc} la={la}", table.get(f"corr lc={lc} la={la}"))


def plot_scales(tables: dict, path) -> None:
    """Heat maps of the held-out length-scale tables: pulls to 3% under
    ``original`` and normalised P_F at the horizon under ``stated``, one row of
    panels per kernel position.

    Parameters
    ----------
    tables : dict
        ``position -> {protocol -> scales table}`` (the ``"scales"`` entries of
        ``correlated.py --scales`` reports).
    path : str or Path
        PNG written atomically.
    """
    from mabgrasp.pictures import pyplot as _pyplot
    from mabgrasp.pictures import save_figure

    plt = _pyplot()
    positions = list(tables)
    fig, axes = plt.subplots(len(positions), 2, figsize=(9.0, 3.6 * len(positions)),
                             squeeze=False)
    for row, position in enumerate(positions):
        lcs, las = SCALES_GRID[position]
        for col, (protocol, key, fmt, cmap) in enumerate((
                ("original", "pulls_to_3pct", "{:.0f}", "viridis_r"),
                ("stated", "final", "{:.3f}", "viridis"))):
            table = tables[position][protocol]
            vals = np.array([[_row(table, position, lc, la)[key] for la in las]
                             for lc in lcs])
            ax = axes[row, col]
            im = ax.imshow(vals, cmap=cmap, aspect="auto")
            for i in range(len(lcs)):
                for j in range(len(las)):
                    ax.text(j, i, fmt.format(vals[i, j]), ha="center", va="center",
                            fontsize=8, color="w")
            ax.set_xticks(range(len(las)), [f"{a:g}" for a in las])
            ax.set_yticks(range(len(lcs)), [f"{c:g}" for c in lcs])
            ax.set_xlabel("angle scale l_psi (rad)")
            ax.set_ylabel("position scale l_c (cells)")
            what = "pulls to 3%" if key == "pulls_to_3pct" else "norm. P_F at 15,000"
            ref = table["dexnet"][key]
            ax.set_title(f"{position} kernel, {protocol}: {what}\n(Dex-Net's rule "
                         f"{fmt.format(ref)}, Thompson {fmt.format(table['thompson'][key])})",
                         fontsize=9)
            fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    save_figure(fig, path)
