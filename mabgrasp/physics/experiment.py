"""Issue 24's experiment: does P_F predict physical success, and do robust grasps
beat nominal ones in physics? (``experiments/physics.py`` runs it.)

Per object and noise level (:func:`object_study`):

* P_F of every candidate by brute force (``screen_samples`` pulls each), then
  ``spread`` candidates picked evenly over the range of P_F and their P_F
  re-estimated on ``refine_samples`` fresh pulls;
* the top grasp of Thompson sampling and of Dex-Net 1.0's rule after ``pulls``
  pulls, ``random_picks`` random candidates (pooled as one row), the nominal
  grasp (:func:`.baselines.nominal_choice`) and the best by Ferrari-Canny on
  the nominal shape (:func:`.baselines.ferrari_canny`);
* physical trials of each (:func:`.simulate.simulate_grasp`): ``trials`` for
  the spread, ``baseline_trials`` for each pick (and each random candidate).
  Trial ``i`` of every arm of an object shares its object pose (common random
  numbers), so the picks'
  differences are paired.

:func:`analyse` pools the objects: Spearman's rho between P_F and success rate
over the spread candidates (pooled and per object), the ROC AUC of P_F as a
score for single trials' success, and each pick's mean success.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from mabgrasp.errors import check_real
from mabgrasp.physics.baselines import TAG_PHYSICS, ferrari_canny, nominal_choice
from mabgrasp.physics.config import TrialConfig
from mabgrasp.rng import generator

#: The picks compared, in report order.
PICKS = ("thompson", "dexnet", "random", "nominal", "ferrari_canny")


def scaled_noise(u, factor: float):
    """``u`` with every standard deviation (pose, approach, friction) times ``factor``.

    Parameters
    ----------
    u : Uncertainty
    factor : float
        ``>= 0``; 1 returns ``u`` unchanged.
    """
    factor = check_real("noise factor", factor, 0.0)
    if factor == 1.0:
        return u
    cov = None
    if u.pose_cov is not None:
        cov = tuple(tuple(x * factor * factor for x in row) for row in u.pose_cov)
    return dataclasses.replace(
        u,
        sigma_psi=u.sigma_psi * factor,
        sigma_y=u.sigma_y * factor,
        sigma_mu=u.sigma_mu * factor,
        sigma_phi=u.sigma_phi * factor,
        sigma_t=u.sigma_t * factor,
        pose_cov=cov,
    )


def pick_spread(p_f: np.ndarray, n: int) -> np.ndarray:
    """``n`` arms whose P_F are closest to ``n`` levels evenly spaced from the
    lowest to the highest P_F (each arm once).

    Parameters
    ----------
    p_f : (K,) float
    n : int

    Returns
    -------
    (min(n, K),) int64, in increasing order of target level
    """
    targets = np.linspace(float(p_f.min()), float(p_f.max()), min(n, p_f.size))
    free = np.ones(p_f.size, dtype=bool)
    out = []
    for t in targets:
        d = np.where(free, np.abs(p_f - t), np.inf)
        k = int(np.argmin(d))
        free[k] = False
        out.append(k)
    return np.array(out, dtype=np.int64)


def policy_picks(model, pulls: int, seed: int) -> dict[str, int]:
    """The top arm of Thompson sampling and of Dex-Net's rule after ``pulls``."""
    from mabgrasp.planning.planner import plan

    return {
        name: plan(model, name, max_pulls=pulls, seed=seed).best_arm
        for name in ("thompson", "dexnet")
    }


def random_arms(n_arms: int, n: int, seed: int) -> np.ndarray:
    """``n`` distinct random arms: several, as one is too noisy a baseline (one
    draw of P_F)."""
    return generator(seed, TAG_PHYSICS, 2).choice(n_arms, n, replace=False)


def studied_arms(chosen: np.ndarray, picks: dict, rand: np.ndarray) -> np.ndarray:
    """Every arm the study simulates, sorted and unique."""
    return np.unique(
        np.concatenate([chosen, np.array(list(picks.values()), np.int64), rand.astype(np.int64)])
    )


def pooled_row(rows: list[dict]) -> dict:
    """One row of several arms' rows: their arms, mean P_F (and epsilon),
    and their trials, outcomes and reasons together."""
    out = {
        "arm": [r["arm"] for r in rows],
        "p_f": float(np.mean([r["p_f"] for r in rows])),
        "trials": sum(r["trials"] for r in rows),
        "successes": sum(r["successes"] for r in rows),
        "outcomes": [o for r in rows for o in r["outcomes"]],
        "reasons": {
            k: sum(r["reasons"].get(k, 0) for r in rows)
            for k in sorted({k for r in rows for k in r["reasons"]})
        },
    }
    if all("epsilon" in r for r in rows):
        out["epsilon"] = float(np.mean([r["epsilon"] for r in rows]))
    return out


def study_rows(
    row, chosen: np.ndarray, picks: dict, rand: np.ndarray, trials: int, baseline_trials: int
) -> tuple[list[dict], dict]:
    """The spread rows (``trials`` each) and the picks' rows (``baseline_trials``
    each), the random arms pooled into ``picks["random"]``; ``row(arm, n)`` runs
    one arm's trials."""
    spread_rows = [row(int(a), trials) for a in chosen]
    pick_rows = {name: row(int(a), baseline_trials) for name, a in picks.items()}
    pick_rows["random"] = pooled_row([row(int(a), baseline_trials) for a in rand])
    return spread_rows, pick_rows


def object_study(
    spec: str,
    *,
    noise: float = 1.0,
    n_grasps: int = 1000,
    spread: int = 20,
    trials: int = 10,
    baseline_trials: int = 20,
    pulls: int = 10_000,
    screen_samples: int = 100,
    random_picks: int = 5,
    refine_samples: int = 1000,
    seed: int = 0,
    config: TrialConfig | None = None,
) -> dict:
    """One object's rows of the experiment (see the module docstring).

    Parameters
    ----------
    spec : str
        Shape file or built-in name.
    noise : float
        Factor on the stated protocol's standard deviations (:func:`scaled_noise`).
    n_grasps, spread, trials, baseline_trials, pulls, screen_samples, refine_samples : int
    random_picks : int
        Random candidates pooled into the ``random`` row (its ``arm`` is their list).
    seed : int
    config : TrialConfig, optional

    Returns
    -------
    dict
        ``shape``, ``noise``, ``pieces``, ``spread`` (rows ``arm, p_f, trials,
        successes, outcomes, reasons``), ``picks`` (pick name to the same row)
        and ``seconds`` (plan, brute force, simulation).
    """
    from mabgrasp.physics.scene import build_scene
    from mabgrasp.physics.simulate import TRIAL_START, object_geometry, run_trials, trial_poses
    from mabgrasp.planar.uncertainty import Uncertainty
    from mabgrasp.planning.planner import as_problem

    cfg = config or TrialConfig()
    t0 = time.perf_counter()
    problem = as_problem(
        spec, n_grasps=n_grasps, seed=seed, uncertainty=scaled_noise(Uncertainty(), noise)
    )
    sampler = problem.sampler(seed)
    screen = sampler.brute_force(screen_samples).p_f
    chosen = pick_spread(screen, spread)
    t1 = time.perf_counter()
    picks = policy_picks(problem, pulls, seed)
    rand = random_arms(problem.n_arms, random_picks, seed)
    eps = ferrari_canny(problem)
    picks["nominal"] = nominal_choice(eps, seed)
    picks["ferrari_canny"] = int(np.argmax(eps))
    t2 = time.perf_counter()
    arms = studied_arms(chosen, picks, rand)
    # Refined P_F on pulls the screen never used (its indices start at 0).
    refined = sampler.brute_force(refine_samples, arms=arms, start=1 << 30).p_f
    p_of = {int(a): float(p) for a, p in zip(arms, refined, strict=True)}
    t3 = time.perf_counter()
    scene = build_scene(object_geometry(problem, cfg), cfg)

    def row(arm: int, n: int) -> dict:
        outs = run_trials(scene, trial_poses(problem, arm, n, seed, cfg, TRIAL_START))
        reasons: dict[str, int] = {}
        for o in outs:
            reasons[o.reason] = reasons.get(o.reason, 0) + 1
        return {
            "arm": int(arm),
            "p_f": p_of[int(arm)],
            "screen_p_f": float(screen[arm]),
            "epsilon": float(eps[arm]),
            "trials": n,
            "successes": int(sum(o.success for o in outs)),
            "outcomes": [int(o.success) for o in outs],
            "reasons": reasons,
        }

    spread_rows, pick_rows = study_rows(row, chosen, picks, rand, trials, baseline_trials)
    t4 = time.perf_counter()
    return {
        "shape": str(spec),
        "noise": float(noise),
        "pieces": len(scene.obj.pieces),
        "spread": spread_rows,
        "picks": pick_rows,
        "seconds": {
            "screen": t1 - t0,
            "plan": t2 - t1,
            "refine": t3 - t2,
            "simulate": t4 - t3,
            "trials": len(chosen) * trials + (len(picks) + len(rand)) * baseline_trials,
        },
    }


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """Area under the ROC curve of ``scores`` for binary ``labels`` (the
    Mann-Whitney statistic, ties counted one half); NaN with one class only."""
    from scipy.stats import rankdata

    labels = np.asarray(labels, dtype=bool)
    pos, neg = int(labels.sum()), int((~labels).sum())
    if pos == 0 or neg == 0:
        return math.nan
    r = rankdata(np.asarray(scores, dtype=np.float64))
    return float((r[labels].sum() - pos * (pos + 1) / 2) / (pos * neg))


def analyse(records: list[dict]) -> dict:
    """Pooled figures of one noise level's object records (:func:`object_study`).

    Returns
    -------
    dict
        ``spearman`` (pooled over spread candidates), ``spearman_objects``
        (median and quartiles of the per-object rho), ``auc`` (per trial),
        ``picks`` (per pick: mean success, its mean P_F, objects), and
        ``thompson_minus`` (per other pick, the paired mean difference of
        success over objects and its 95% normal interval), and
        ``robust_minus_nominal`` (its nominal entry).
    """
    from scipy.stats import spearmanr

    p, rate, scores, labels, per_obj = [], [], [], [], []
    for rec in records:
        ps = np.array([r["p_f"] for r in rec["spread"]])
        rs = np.array([r["successes"] / r["trials"] for r in rec["spread"]])
        p.extend(ps)
        rate.extend(rs)
        for r in rec["spread"]:
            scores.extend([r["p_f"]] * r["trials"])
            labels.extend(r["outcomes"])
        if np.ptp(rs) > 0 and np.ptp(ps) > 0:
            per_obj.append(float(spearmanr(ps, rs).statistic))
    out = {
        "objects": len(records),
        "candidates": len(p),
        "spearman": float(spearmanr(p, rate).statistic) if len(p) > 2 else math.nan,
        "auc": roc_auc(np.array(scores), np.array(labels)),
        "trial_success": float(np.mean(labels)) if labels else math.nan,
    }
    if per_obj:
        q = np.percentile(per_obj, [25, 50, 75])
        out["spearman_objects"] = {
            "n": len(per_obj),
            "q25": float(q[0]),
            "median": float(q[1]),
            "q75": float(q[2]),
        }
    picks = {}
    for name in PICKS:
        rows = [rec["picks"][name] for rec in records if name in rec["picks"]]
        if rows:
            picks[name] = {
                "success": float(np.mean([r["successes"] / r["trials"] for r in rows])),
                "p_f": float(np.mean([r["p_f"] for r in rows])),
                "objects": len(rows),
            }
    out["picks"] = picks

    # Paired over objects (trial i of every pick of an object shares its object
    # pose): Thompson's success minus each other pick's, with a normal 95% interval.
    def rate(rec: dict, name: str) -> float:
        r = rec["picks"][name]
        return r["successes"] / r["trials"]

    out["thompson_minus"] = {}
    for name in PICKS[1:]:
        # (The 3D study has no Ferrari-Canny pick: only objects with both count.)
        diffs = [rate(rec, "thompson") - rate(rec, name) for rec in records if name in rec["picks"]]
        if len(diffs) > 1:
            m = float(np.mean(diffs))
            se = float(np.std(diffs, ddof=1) / math.sqrt(len(diffs)))
            out["thompson_minus"][name] = {"mean": m, "ci95": [m - 1.96 * se, m + 1.96 * se]}
    if "nominal" in out["thompson_minus"]:
        out["robust_minus_nominal"] = out["thompson_minus"]["nominal"]
    return out
