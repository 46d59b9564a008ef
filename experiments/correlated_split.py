"""The split scheme's subsets for the correlated policies (issue 15), for
``experiments/correlated.py --split N``: arcs of the axis angle, so kernel
neighbours mostly share a subset, against random subsets, whose cross-subset
neighbours' evidence is lost (it is not forwarded)."""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.experiments.curves import normalised_at, pulls_to_mean_within
from mabgrasp.experiments.runs import run_seed
from mabgrasp.experiments.study import StudyConfig


def split_effect(cfg: StudyConfig, objects: int, horizon: int, check_every: int, prepare,
                 round_pulls: int | None = None) -> dict:
    """The split scheme's subsets for thompson-corr: arcs of the axis angle
    (neighbours share a subset) against random subsets (cross-subset
    neighbours' evidence is lost), M = 2 and 4, on the first ``objects`` runs;
    serial thompson-corr and plain Thompson beside them. ``round_pulls``: the
    split plans' pulls a round (None: the scheme's default, ``max(2 M sub_batch,
    M min_round_pulls, horizon / 25)``, M x 500 here); a plan records once a
    round, so smaller rounds read its curve finer. ``prepare`` is
    ``correlated.prepare`` (run ``i``'s problem, truth and live sampler)."""
    from tqdm.auto import tqdm

    from mabgrasp.bandits.correlated import CorrelatedThompson
    from mabgrasp.distributed import plan_distributed, ray_session
    from mabgrasp.planning.planner import Planner, build_stopping

    grid = np.arange(check_every, horizon + 1, check_every)
    labels = ["thompson (serial)", "thompson-corr (serial)"] + [
        f"split M={m} {how}" for m in (2, 4) for how in ("angle", "random")]
    curves = {k: [] for k in labels}
    kept = {k: [] for k in labels[2:]}
    with ray_session(num_cpus=2):
        for i in tqdm(range(objects), desc="split subsets", unit="obj"):
            run = prepare(cfg, i)
            truth, seed = run["truth"], run_seed(cfg, i)
            plans = {
                "thompson (serial)": Planner(run["source"], "thompson", build_stopping(horizon),
                                             seed=seed, check_every=check_every,
                                             init_pulls=cfg.init_pulls).run(),
                "thompson-corr (serial)": Planner(
                    run["source"], CorrelatedThompson(), build_stopping(horizon), seed=seed,
                    check_every=check_every, init_pulls=cfg.init_pulls).run()}
            for m in (2, 4):
                for how in ("angle", "random"):
                    pol = CorrelatedThompson(split=how)
                    label = f"split M={m} {how}"
                    plans[label] = res = plan_distributed(
                        run["source"], pol, scheme="split", arms_per_round=m,
                        max_pulls=horizon, seed=seed, round_pulls=round_pulls)
                    kept[label].append(_weight_kept(run["source"], how, m, seed, horizon))
            for label, res in plans.items():
                curves[label].append(normalised_at(res.trace, grid, truth))
    marks = [m for m in (2000, 5000, 15000) if m <= horizon]
    print(f"\n-- split scheme subsets for thompson-corr, {objects} objects --")
    print(f"{'':24s} {'to 3%':>6s} " + " ".join(f"{'@' + str(m):>7s}" for m in marks)
          + "  kernel weight inside subsets")
    table = {}
    for label, cs in curves.items():
        c = np.stack(cs)
        vals = [float(c[:, np.searchsorted(grid, m)].mean()) for m in marks]
        w = kept.get(label)
        table[label] = {"pulls_to_3pct": pulls_to_mean_within(grid, c, 0.03),
                        "norm_pf": vals, "weight_kept": None if not w else float(np.mean(w))}
        print(f"  {label:22s} {table[label]['pulls_to_3pct']:6.0f} "
              + " ".join(f"{v:7.4f}" for v in vals)
              + ("" if not w else f"  {np.mean(w):.2f}"))
    for m in (2, 4):
        # Paired over objects: the same object, seed and pulls in both plans.
        d = np.stack(curves[f"split M={m} angle"]) - np.stack(curves[f"split M={m} random"])
        at = [d[:, np.searchsorted(grid, t)] for t in marks]
        diff = [(float(v.mean()),
                 float(v.std(ddof=1) / math.sqrt(objects)) if objects > 1 else math.nan)
                for v in at]
        table[f"M={m} angle - random"] = {"at": marks, "mean_se": diff}
        print(f"  M={m} arcs - random, paired: "
              + "  ".join(f"@{t}: {a:+.4f} +- {b:.4f}" for t, (a, b) in zip(marks, diff,
                                                                             strict=True)))
    return table


def _weight_kept(source, how: str, m: int, seed: int, horizon: int) -> float:
    """Share of the kernel weight between distinct arms that stays inside a
    subset, for the subsets the split scheme draws
    (:func:`mabgrasp.distributed.split.draw_subsets`)."""
    from mabgrasp.bandits.context import PolicyContext
    from mabgrasp.bandits.correlated import CorrelatedThompson
    from mabgrasp.distributed.split import draw_subsets

    pol = CorrelatedThompson(split=how)
    pol.prepare(PolicyContext.for_source(source, horizon, seed))
    subsets = draw_subsets(pol, pol.n_arms, m, seed)
    which = np.empty(pol.n_arms, np.int64)
    for s, arms in enumerate(subsets):
        which[np.asarray(arms)] = s
    rows, cols, w = pol.lists.pairs()
    w = w.astype(np.float64)
    return float(w[which[rows] == which[cols]].sum() / max(w.sum(), 1e-300))
