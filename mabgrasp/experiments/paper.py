"""The paper's experiments: Fig. 1, 4, 5, 6, Table I, timing, distributed schemes.

Each experiment writes PNG plots, CSV/JSON data and a markdown section into the
output folder; ``all`` runs everything and writes ``report.md``. The study
behind Fig. 1 and 4 (and reused by Fig. 5) is cached in the output folder, keyed
by its configuration, so running the figures one by one computes it once.

This module holds the sizes of every experiment (:func:`settings`), the runner
of the named experiments (:func:`run_experiments`) and the command line; the
experiments themselves are in :mod:`~mabgrasp.experiments.figures`,
:mod:`~mabgrasp.experiments.tables`, :mod:`~mabgrasp.experiments.timing` and
:mod:`~mabgrasp.experiments.schemes`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from mabgrasp.errors import ConfigError, check_int
from mabgrasp.experiments.figures import exp_fig1, exp_fig4, exp_fig5, exp_fig6
from mabgrasp.experiments.output import _fmt_pulls, _write_csv, atomic_write_text, ensure_dir
from mabgrasp.experiments.parallel import StudyPool, _cached
from mabgrasp.experiments.provenance import output_snapshot, stamp_outputs
from mabgrasp.experiments.schemes import exp_distributed
from mabgrasp.experiments.setups import PROTOCOLS, check_protocol
from mabgrasp.experiments.study import StudyConfig, original_policies, paper_policies
from mabgrasp.experiments.timing import exp_timing
from mabgrasp.version import RESULTS_VERSION, key_digest

EXPERIMENTS = ("fig1", "fig4", "fig5", "fig6", "table1", "timing", "distributed", "all")


def settings(quick: bool, dataset: str | None, seed: int, protocol: str = "original") -> dict:
    """Sizes of every experiment, full or ``--quick``, under ``protocol``.

    The sampling, truth, horizon, initial pulls and pruning period come from
    :func:`mabgrasp.config.presets.get_protocol`; ``--quick`` shrinks only the number
    of objects, K and the horizon.
    """
    from mabgrasp.config.presets import get_protocol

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


def exp_table1(ctx) -> str:
    """Table I: Thompson sampling's pulls to 3% at low, medium, high uncertainty."""
    from mabgrasp.experiments.tables import table1

    return table1(ctx, _cached, _write_csv, _fmt_pulls)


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
    before = output_snapshot(out_dir)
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
        f"seconds per experiment: {json.dumps(timings)}; results version "
        f"{RESULTS_VERSION}, configuration hash `{key_digest(cfg.key(), 16)}`.", "",
    ]
    report = out_dir / ("report.md" if "all" in names or len(names) > 1 else f"{names[0]}.md")
    atomic_write_text(report, "\n".join(header + sections))
    atomic_write_text(out_dir / f"config_{'_'.join(names)}.json",
                      json.dumps({"study": cfg.key(), "results_version": RESULTS_VERSION,
                                  "timings_s": timings}, indent=1))
    stamp_outputs(out_dir, cfg.key(), before)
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
    p.add_argument("name", nargs="+", choices=EXPERIMENTS, help="experiments to run")
    p.add_argument("--quick", action="store_true", help="few objects, fewer pulls (~2 min)")
    p.add_argument("--dataset", default=None,
                   help="folder of silhouettes, e.g. ../shared/data/kimia99 (default: built-ins)")
    p.add_argument("--out", default=None, help="output folder")
    from mabgrasp.cli.config_cmd import protocol_name

    # Experiments default to the code's protocol: the one the paper's figures came from.
    p.add_argument("--protocol", type=protocol_name, default="original",
                   help=f"{' or '.join(PROTOCOLS)}: what the paper's code did (default) or "
                        "its text taken literally")
    p.add_argument("--seed", type=int, default=0, help="seed of the study (0)")
    p.add_argument("--runs", type=int, default=None,
                   help="objects of the main study (default 100 original, 50 stated)")
    p.add_argument("--table1-runs", type=int, default=None,
                   help="objects per Table I cell (default 10)")
    p.add_argument("--fig6-runs", type=int, default=None,
                   help="objects of Fig. 6 (default 20 original, 10 stated)")
    p.add_argument("--processes", type=int, default=None,
                   help="worker processes (default: the CPU count)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def run_from_args(args) -> int:
    report = run_experiments(args.name, quick=args.quick, dataset=args.dataset, out=args.out,
                             seed=args.seed, progress=not args.no_progress,
                             processes=args.processes, protocol=check_protocol(args.protocol),
                             runs=args.runs, table1_runs=args.table1_runs,
                             fig6_runs=args.fig6_runs)
    print(report)
    return 0
