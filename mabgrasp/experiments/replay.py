"""The shared outcome table of the paper's code, replayed in order.

The MATLAB code behind the paper's figures (GitHub ``jeffmahler/GPIS``, commits
``3d25aa9``/``fcc3984``, ``matlab/bandit_sampling/``) drew N = 1000 (shape, pose)
samples per object, evaluated every one of the K grasps on each of them, and so
held an ``N x K`` table of 0/1 outcomes (``collect_samples.m``). Every policy
replays arm ``k``'s column in order (``evaluate_grasp.m``); the ground truth of
every grasp is ``(S + 1) / (N + 2)`` on that same table (``Value(:, 3)``), and a
policy's curve at pull ``t`` is ``truth[chosen] / max(truth)``
(``analyze_final_regret.m``: ``pfc = (v - regret) / v``).

When an arm has used all N of its samples the code ends the run
(``evaluate_grasp`` returns -1 and the policy's loop breaks) and carries the
last simple regret to the end of the horizon (``regret(t:end) = regret(t-1)``).
:class:`SharedTableSource` does the same: the pull that would read past the
table raises :class:`TableExhausted`, and :func:`replay_policy` holds the choice
made at that moment up to the horizon. A batch of pulls (uniform allocation,
pruning, halving) that would cross the end is not applied; the planner cuts
batches at every trace point, so this loses fewer than ``check_every`` pulls.

The table truth judges a policy on the very samples it learned from, and the
maximum of K noisy estimates overstates the best grasp (the winner's curse).
:func:`fresh_truth` re-estimates the grasps that matter on samples no policy
saw, so that both readings can be shown side by side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mabgrasp.errors import ConfigError


class TableExhausted(Exception):  # noqa: N818 - a signal, not an error of the user
    """An arm asked for a sample past the end of the shared table."""


class SharedTableSource:
    """Replay a ``(K, N)`` outcome table in order; past its end, the run ends.

    Parameters
    ----------
    outcomes : (K, N) bool
        ``outcomes[k, j]`` is arm ``k``'s ``j``-th sample.
    problem : GraspProblem, optional
        The problem the table was sampled from: its candidates are the grasp
        features that the correlated policies share evidence by.
    """

    def __init__(self, outcomes: np.ndarray, problem=None) -> None:
        self.problem = problem
        outcomes = np.asarray(outcomes)
        if outcomes.ndim != 2 or outcomes.shape[1] < 1:
            raise ConfigError(f"outcomes must be a (K, N) table, got shape {outcomes.shape}")
        self.outcomes = outcomes.astype(np.uint8)
        self.width = int(outcomes.shape[1])

    @property
    def n_arms(self) -> int:
        return int(self.outcomes.shape[0])

    def pull(self, arms, pulls) -> np.ndarray:
        """Rewards ``(n,) uint8``; raises :class:`TableExhausted` past the table."""
        arms = np.asarray(arms, dtype=np.int64)
        pulls = np.asarray(pulls, dtype=np.int64)
        if pulls.size and int(pulls.max()) >= self.width:
            raise TableExhausted
        return self.outcomes[arms, pulls]

    def rewards_ahead(self, arms, starts, width: int):
        """The table ahead of ``starts``: ``(n, width) uint8`` and valid lengths
        ``(n,)`` (0 once an arm's column is used up: the planner then calls
        :meth:`pull`, which ends the run)."""
        arms = np.asarray(arms, dtype=np.int64).ravel()
        starts = np.asarray(starts, dtype=np.int64).ravel()
        lengths = np.clip(self.width - starts, 0, width)
        j = np.minimum(starts[:, None] + np.arange(width)[None, :], self.width - 1)
        return self.outcomes[arms[:, None], j], lengths


def table_truth(outcomes: np.ndarray) -> np.ndarray:
    """The code's ground truth ``(S + 1) / (N + 2)`` per arm, ``(K,)``."""
    n = outcomes.shape[1]
    return (outcomes.sum(axis=1) + 1.0) / (n + 2.0)


@dataclass(frozen=True)
class Replay:
    """One policy's run on the shared table, read on the checkpoint grid.

    Attributes
    ----------
    best : (T,) int64
        The arm held at each checkpoint (after the run ended: the one held then).
    ci_width : (T,) float64
        Width of its 95% interval (after the run ended: the width then).
    wall_s : (T,) float64
    ended_at : int or None
        Pulls made when an arm ran out of samples (None: the horizon was reached).
    pulls_per_arm : (K,) int64
    decision_s, sampling_s : float
    """

    best: np.ndarray
    ci_width: np.ndarray
    wall_s: np.ndarray
    ended_at: int | None
    pulls_per_arm: np.ndarray
    decision_s: float
    sampling_s: float


def replay_policy(planner, grid: np.ndarray) -> Replay:
    """Run ``planner`` (on a :class:`SharedTableSource`) and read it on ``grid``.

    Parameters
    ----------
    planner : mabgrasp.planning.planner.Planner
    grid : (T,) int64
        Checkpoints, multiples of the planner's ``check_every``.
    """
    ended = None
    try:
        res = planner.run()
    except TableExhausted:
        res = planner.result()
        ended = planner.posterior.total_pulls
    tr = res.trace
    best = np.full(grid.size, int(res.best_arm), dtype=np.int64)
    width = np.full(grid.size, float(res.ci_high - res.ci_low))
    wall = np.full(grid.size, float(tr["wall_s"][-1]) if len(tr["wall_s"]) else np.nan)
    last = int(tr["pulls"][-1]) if len(tr["pulls"]) else 0
    seen = grid <= last
    idx = np.searchsorted(tr["pulls"], grid[seen])
    best[seen] = tr["best"][idx]
    width[seen] = (tr["ci_high"] - tr["ci_low"])[idx]
    wall[seen] = tr["wall_s"][idx]
    return Replay(best=best, ci_width=width, wall_s=wall, ended_at=ended,
                  pulls_per_arm=planner.posterior.pulls.round().astype(np.int64),
                  decision_s=float(res.decision_s), sampling_s=float(res.sampling_s))


def fresh_truth(sampler, arms: np.ndarray, n_samples: int, start: int) -> dict:
    """P_F of ``arms`` from ``n_samples`` samples no policy saw.

    Parameters
    ----------
    sampler : RewardSampler
    arms : (m,) int
    n_samples : int
    start : int
        First pull index. A run on a table of N samples never reads index N or
        beyond, so ``start = N`` gives fresh samples (through the sampler's
        cache of the first indices, which is much cheaper than far indices).

    Returns
    -------
    dict with ``arms`` (m,) and ``p_f`` (m,) ``(S + 1) / (n + 2)``.
    """
    arms = np.unique(np.asarray(arms, dtype=np.int64))
    table = sampler.outcome_table(n_samples, arms=arms, start=start)
    return {"arms": arms, "p_f": table_truth(table.outcomes)}


def landscape(truth: np.ndarray) -> dict:
    """How crowded the top of the P_F landscape is: the best P_F and how many
    grasps lie within 3% and 10% (relative) of it."""
    best = float(truth.max())
    return {"best": best, "within_3pct": int((truth >= 0.97 * best).sum()),
            "within_10pct": int((truth >= 0.90 * best).sum())}
