"""Time per iteration of the paper's four policies, split into decision and
sampling time (live sampler, one pull per decision)."""

from __future__ import annotations

import numpy as np

from mabgrasp.experiments.output import _write_csv
from mabgrasp.experiments.runs import run_problem

#: The paper's time per iteration, for the side-by-side table.
PAPER_MS_PER_ITER = {"uniform": 31.6, "pruning": 31.2, "thompson": 30.4, "gittins": 30.2}


def exp_timing(ctx) -> str:
    """Time per iteration, split into decision time and sampling time (live sampler)."""
    from mabgrasp.planning.planner import Planner, build_stopping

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
        paper = PAPER_MS_PER_ITER[spec.name]
        rows.append([spec.label, dec, smp, dec + smp, paper])
        md.append(f"| {spec.label} | {dec:.4f} | {smp:.4f} | {dec + smp:.4f} | "
                  f"{paper} (≈30 sampling) | {paper / (dec + smp):,.0f}× |")
    _write_csv(ctx["out"] / "timing.csv", ["policy", "decision_ms", "sampling_ms", "total_ms",
                                           "paper_ms"], rows)
    return "\n".join([
        f"## Time per iteration (`{base.protocol}`)", "",
        f"One pull per iteration, {n:,} iterations, K = {problem.n_arms}, live sampler "
        "(shape grids sampled on first use and cached), on this machine (2 cores, one used).",
        "", "| policy | decision ms | sampling ms | total ms | paper ms | speed-up |",
        "|---|---|---|---|---|---|", *md, ""])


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
