"""The distributed schemes against serial Thompson sampling: convergence in pulls
and in wall-clock seconds."""

from __future__ import annotations

import numpy as np

from mabgrasp.experiments.curves import last_record, normalised_at, pulls_to_mean_within
from mabgrasp.experiments.output import _curve_plot, _fmt_pulls, _write_csv, curve_styles
from mabgrasp.experiments.parallel import _cached
from mabgrasp.experiments.runs import prepare_run, run_problem
from mabgrasp.experiments.study import StudyConfig
from mabgrasp.pictures import pyplot as _pyplot
from mabgrasp.pictures import save_figure

#: The schemes compared with serial Thompson sampling: (label, scheme, M).
_SCHEMES = (("split M=2", "split", 2), ("batch M=8", "batch", 8))


def exp_distributed(ctx) -> str:
    """Convergence of the distributed schemes, in pulls and in wall-clock seconds."""
    from mabgrasp.distributed import plan_distributed, ray_session
    from mabgrasp.planning.planner import Planner, build_stopping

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
                for label, scheme, m in _SCHEMES:
                    results[label] = plan_distributed(run["source"], "thompson", scheme=scheme,
                                                      workers=2, arms_per_round=m,
                                                      max_pulls=horizon, seed=i)
                out.append((run["truth"], results))
        return out

    all_results = _cached(distributed_key(base, runs, horizon), ctx, "distributed", compute)
    for truth, results in all_results:
        for k, res in results.items():
            tr = res.trace
            curves[k].append(normalised_at(tr, grid, truth))
            # Wall time of the last record at or before each checkpoint (0 before it).
            idx = last_record(tr["pulls"], grid)
            walls[k].append(np.where(idx >= 0, tr["wall_s"][np.maximum(idx, 0)], 0.0))
    curves = {k: np.stack(v) for k, v in curves.items()}
    walls = {k: np.stack(v).mean(axis=0) for k, v in walls.items()}
    _curve_plot(grid, curves, "P_F(chosen) / P_F(best)", "Distributed schemes (pulls)",
                out / "distributed_pulls.png", ref=0.97)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (k, arr), (colour, style) in zip(curves.items(), curve_styles(len(curves)),
                                         strict=True):
        ax.plot(walls[k], arr.mean(axis=0), label=k, color=colour, ls=style)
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


def distributed_key(base: StudyConfig, runs: int, horizon: int) -> str:
    """The cache key of :func:`exp_distributed`: the study's key, the run count and
    horizon, the serial policy's parameters and each scheme's whole
    :class:`~mabgrasp.distributed.settings.DistributedConfig` (its defaults, e.g.
    the split scheme's ``min_round_pulls``, included; the seed is the run index)."""
    from dataclasses import asdict

    from mabgrasp.bandits.registry import policy_params
    from mabgrasp.distributed.settings import DistributedConfig

    schemes = [asdict(DistributedConfig(scheme=s, workers=2, arms_per_round=m, max_pulls=horizon))
               for _, s, m in _SCHEMES]
    return repr((base.key(), runs, horizon, policy_params("thompson"), schemes))


def _distributed_run(cfg: StudyConfig, i: int) -> dict:
    """Source and truth of run ``i`` for the distributed schemes."""
    if not cfg.shared_table:
        return prepare_run(cfg, i)
    from mabgrasp.experiments.runs import HybridSource, run_seed
    from mabgrasp.experiments.shared_runs import shared_table
    from mabgrasp.models.outcomes import OutcomeTable

    _, problem = run_problem(cfg, i)
    sampler, outcomes, truth = shared_table(problem, cfg, run_seed(cfg, i))
    return {"source": HybridSource(OutcomeTable(outcomes=outcomes), sampler), "truth": truth}
