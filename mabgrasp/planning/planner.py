"""The anytime bandit grasp planner (one process, no Ray).

The planner ties a reward source (a :class:`~mabgrasp.planar.sampler.RewardSampler`, a
replayed :class:`~mabgrasp.models.outcomes.OutcomeTable` or synthetic Bernoulli arms) to
a policy and stopping rules.

Batch semantics: at each decision the planner asks the policy how many pulls it
may take before it must see their rewards (``policy.max_batch``): 1 for the
paper's sequential policies (Thompson, Gittins, Bayes-UCB, top-two Thompson),
2 for KL-LUCB's leader and challenger, and up to a whole schedule for uniform
allocation, pruning (until the next pruning point) and sequential halving (until
the end of a round). These batches give the same law as pulling one at a time.
Batches are also cut at every trace/check point, so stopping rules are checked
every ``check_every`` pulls, and the planner can be stopped between any two
decisions (it is anytime) and returns its current best.

Every pull goes through one :class:`~mabgrasp.planning.stepper.Stepper`, the
Python loop the distributed schemes use too.

Fused paths (:mod:`mabgrasp.planning.fused`): when the policy decides inside
numba (a :class:`~mabgrasp.bandits.fused_form.FusedPolicy`: the Thompson and
the correlated policies), the planner runs whole stretches between check points
in one numba loop, with rewards either looked up in a per-arm cache filled ahead
of time (sources with ``rewards_ahead``: outcome tables, the experiments'
replay, synthetic arms) or evaluated for exactly the decided (arm, pull) by the
model's numba evaluator (``live_rewards``: the planar sampler's on its cached
shape grids, common random numbers). Rewards are pure functions of (arm, pull
index), so the result is the Python loop's; the live sampler is never asked
ahead. On these paths ``decision_s`` covers the whole fused loop, rewards
evaluated inside it included, and ``sampling_s`` what ran in Python (new shape
grids, refills).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import cast

import numpy as np

from mabgrasp.bandits.context import PolicyContext
from mabgrasp.bandits.policies import Policy
from mabgrasp.bandits.posterior import BetaPosterior
from mabgrasp.bandits.registry import build_policy
from mabgrasp.bandits.step import assign_pull_indices
from mabgrasp.bandits.stopping import AnyOf, Budget, IntervalWidth, Separation, StoppingRule
from mabgrasp.errors import ConfigError, check_int
from mabgrasp.models.contract import GraspModel, model_of
from mabgrasp.planning.result import PlanResult, Trace
from mabgrasp.planning.stepper import Stepper
from mabgrasp.rng import (
    TAG_PLANNER,
    TAG_RECOMMEND,
    DeferredGenerator,
    check_seed,
    generator,
)

__all__ = [
    "Planner",
    "PlanResult",
    "Trace",
    "assign_pull_indices",
    "build_stopping",
    "plan",
    "as_problem",
    "pulls_to_within",
]


def build_stopping(
    max_pulls: int, epsilon: float | None = None, rule: str = "interval", level: float = 0.95
) -> StoppingRule:
    """The budget, optionally combined with Eq. 5 (``rule="interval"``) or the
    separation rule (``rule="separation"``) at width ``epsilon``."""
    stop: StoppingRule = AnyOf((Budget(check_int("max_pulls", max_pulls, 1)),))
    if epsilon is not None:
        if rule == "interval":
            stop = stop | IntervalWidth(epsilon, level)
        elif rule == "separation":
            stop = stop | Separation(epsilon, level)
        else:
            raise ConfigError(f"rule must be 'interval' or 'separation', got {rule!r}")
    return stop


def _budget_of(stop: StoppingRule) -> int | None:
    rules = stop.rules if isinstance(stop, AnyOf) else (stop,)
    for r in rules:
        if isinstance(r, Budget):
            return r.max_pulls
    return None


class Planner:
    """Anytime planner over a reward source.

    Parameters
    ----------
    source : object
        Has ``n_arms`` and ``pull(arms, pulls) -> (n,) rewards``.
    policy : Policy or str
    stopping : StoppingRule
        Must include a :class:`Budget` (the loop needs an end).
    seed : int
        Seeds the policy's generator.
    check_every : int, optional
        Pulls between trace rows and stopping checks; default ``max(1, T/500)``
        capped at 100.
    progress : bool
        Show a tqdm progress bar.
    alpha0, beta0 : float
        Beta prior.
    fused : bool
        Allow the fused paths (see the module docstring); off, every pull goes
        through the Python loop, which splits decision and sampling time exactly.
    init_pulls : int
        Pull every arm this many times first, in arm order, before the policy
        decides (the authors' code pulled each arm once); these pulls count
        towards the budget and the trace.
    verify_pulls : int
        After the plan, pull the returned grasp this many times at fresh pull
        indices and attach their Clopper-Pearson interval
        (:func:`mabgrasp.planning.verify.verify`; ``PlanResult.verified``): a 95% interval
        that selection does not bias, unlike the own-pull ``ci_low, ci_high``.
        Not counted in ``pulls``. 0 (default): off.
    """

    def __init__(
        self,
        source,
        policy: Policy | str,
        stopping: StoppingRule,
        *,
        seed: int = 0,
        check_every: int | None = None,
        progress: bool = False,
        alpha0: float = 1.0,
        beta0: float = 1.0,
        fused: bool = True,
        init_pulls: int = 0,
        verify_pulls: int = 0,
    ) -> None:
        self.source = source
        policy = build_policy(policy)
        self.stopping = stopping
        budget = _budget_of(stopping)
        if budget is None:
            raise ConfigError("the stopping rules must include a Budget")
        self.budget = budget
        self.seed = check_seed(seed)
        n = int(source.n_arms)
        self.posterior = BetaPosterior(n, alpha0, beta0)
        self.counts = np.zeros(n, dtype=np.int64)
        self.rng = generator(self.seed, TAG_PLANNER)
        self.check_every = int(check_every or max(1, min(100, budget // 500)))
        if self.check_every < 1:
            raise ConfigError(f"check_every must be >= 1, got {check_every!r}")
        self.progress = progress
        self.init_pulls = check_int("init_pulls", init_pulls, 0)
        self.verify_pulls = check_int("verify_pulls", verify_pulls, 0)
        self._verified: dict = {}
        self._init_total = min(self.init_pulls * n, budget)
        policy.prepare(PolicyContext.for_source(source, budget, self.seed))
        self.trace = Trace()
        self.pulls = 0
        self.stop_reason = "running"
        #: Seconds of the planner's own checks (recommendations, stopping rules).
        self._t_check = 0.0
        self._t0 = 0.0
        self._elapsed = 0.0
        self._stepper = Stepper(
            policy, self.posterior, self.counts, self.rng, source=source, fused=fused
        )

    @property
    def policy(self) -> Policy:
        """The policy (assignable, as when resuming from a saved state)."""
        return self._stepper.policy

    @policy.setter
    def policy(self, policy: Policy) -> None:
        self._stepper.policy = policy

    @property
    def _fused(self) -> str | None:
        """The fused loop's mode, or None."""
        return self._stepper.mode

    @property
    def cache_width(self) -> int:
        """Rewards cached ahead per arm on the fused cached path (default 64;
        set it before the first pull)."""
        return self._stepper.cache_width

    @cache_width.setter
    def cache_width(self, width: int) -> None:
        self._stepper.cache_width = int(width)

    def _init_step(self, room: int) -> int:
        """Pulls of the initial sweep (``init_pulls`` per arm, in arm order)."""
        k = min(room, self._init_total - self.pulls)
        arms = np.arange(self.pulls, self.pulls + k, dtype=np.int64) % self.posterior.n_arms
        self._stepper.pull(arms, assign_pull_indices(self.counts, arms))
        return k

    def _recommend_rng(self) -> np.random.Generator:
        # Tie-breaks of recommendations have a stream of their own, a function of
        # (seed, pulls): how often the planner checks changes no decision. Made
        # only if a recommendation draws (most find no tie).
        # A DeferredGenerator stands in for the Generator it makes on first use.
        return cast(np.random.Generator, DeferredGenerator(self.seed, TAG_RECOMMEND, self.pulls))

    def _record(self) -> bool:
        best = self.policy.recommend(self.posterior, self._recommend_rng())
        lo, hi = self.posterior.interval(best)
        self.trace.append(
            self.pulls,
            best,
            self.posterior.mean(best),
            lo,
            hi,
            self._elapsed + (time.perf_counter() - self._t0),
        )
        fired = self.stopping.which(self.posterior, best, self.pulls)
        if fired:
            self.stop_reason = fired
            return True
        return False

    def run(self, max_steps: int | None = None) -> PlanResult:
        """Pull until a stopping rule fires (or ``max_steps`` more pulls).

        Returns
        -------
        PlanResult
        """
        self._t0 = time.perf_counter()
        bar = None
        if self.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=self.budget, unit="pull", desc=self.policy.name, leave=False)
            bar.update(self.pulls)
        limit = self.pulls + max_steps if max_steps is not None else None
        done = self.stop_reason not in ("running", "paused")
        if not done and not self.trace.pulls:
            done = self._record()
        pc = time.perf_counter
        next_check = (self.pulls // self.check_every + 1) * self.check_every
        while not done:
            room = min(next_check, self.budget) - self.pulls
            if limit is not None:
                room = min(room, limit - self.pulls)
            if room <= 0:
                self.stop_reason = "paused"
                break
            if self.pulls < self._init_total:
                self.pulls += self._init_step(room)
            else:
                self.pulls += int(self._stepper.advance(room)[0].size)
            if self.pulls >= next_check or self.pulls >= self.budget:
                t_d = pc()
                done = self._record()
                self._t_check += pc() - t_d
                next_check = (self.pulls // self.check_every + 1) * self.check_every
                if bar is not None:
                    bar.update(self.pulls - bar.n)
        if bar is not None:
            bar.close()
        self._elapsed += time.perf_counter() - self._t0
        return self.result()

    def result(self) -> PlanResult:
        """The current best (anytime)."""
        best = self.policy.recommend(self.posterior, self._recommend_rng())
        lo, hi = self.posterior.interval(best)
        model = model_of(self.source)
        grasp = model.grasp(int(best)) if model is not None else None
        verified = None
        if self.verify_pulls:
            if best not in self._verified:
                from mabgrasp.planning.verify import verify

                self._verified[best] = verify(self.source, int(best), self.verify_pulls)
            verified = self._verified[best]
        return PlanResult(
            best_arm=int(best),
            p_f=float(self.posterior.mean(best)),
            ci_low=float(lo),
            ci_high=float(hi),
            pulls=int(self.pulls),
            wall_s=float(self._elapsed),
            decision_s=float(self._stepper.decide_s + self._t_check),
            sampling_s=float(self._stepper.sample_s),
            policy=self.policy.name,
            seed=self.seed,
            stop_reason=self.stop_reason,
            trace=self.trace.arrays(),
            grasp=grasp,
            verified=verified,
        )


def plan(
    shape_or_problem,
    policy: str | Policy = "thompson",
    *,
    n_grasps: int = 1000,
    max_pulls: int = 10_000,
    epsilon: float | None = None,
    rule: str = "interval",
    seed: int = 0,
    crn: bool = True,
    check_every: int | None = None,
    progress: bool = False,
    init_pulls: int = 0,
    verify_pulls: int = 0,
    policy_params: Mapping | None = None,
    **problem_kwargs,
) -> PlanResult:
    """Plan a grasp in this process.

    Parameters
    ----------
    shape_or_problem : str, Path, Shape or GraspModel
        A built-in shape name, an image path, a :class:`~mabgrasp.planar.shapes.Shape`
        or a ready grasp model (:class:`~mabgrasp.models.contract.GraspModel`).
    policy : str or Policy
        One of ``mabgrasp.bandits.POLICY_NAMES`` or a policy object.
    n_grasps : int
        Candidate grasps ``K`` (ignored for a ready problem).
    max_pulls : int
        Budget ``T_s``.
    epsilon : float, optional
        Also stop by Eq. 5 (or the separation rule) at this width.
    rule : {"interval", "separation"}
    seed : int
        Seeds the problem, the sampler and the policy: same seed, same answer.
    crn : bool
        Common random numbers in the sampler.
    progress : bool
        tqdm progress bar.
    init_pulls : int
        Pull every arm this many times before the policy decides (see :class:`Planner`).
    verify_pulls : int
        Fresh samples of the returned grasp for ``PlanResult.verified`` (see
        :class:`Planner`; 0: off).
    policy_params : mapping, optional
        The named policy's own constructor parameters (``{name: value}``),
        checked against its signature
        (:func:`~mabgrasp.bandits.registry.build_policy`, the builder of every
        front end); not with a built policy.
    **problem_kwargs
        The model's own options (planar: ``grid_size`` and those of
        :func:`~mabgrasp.planar.problem.build_problem`).

    Returns
    -------
    PlanResult
    """
    stop = build_stopping(max_pulls, epsilon, rule)
    policy = build_policy(policy, policy_params or {})
    problem = as_problem(shape_or_problem, n_grasps=n_grasps, seed=seed, **problem_kwargs)
    planner = Planner(
        problem.sampler(seed, crn=crn),
        policy,
        stop,
        seed=seed,
        check_every=check_every,
        progress=progress,
        init_pulls=init_pulls,
        verify_pulls=verify_pulls,
    )
    return planner.run()


def as_problem(obj, *, n_grasps: int = 1000, seed: int = 0, **options) -> GraspModel:
    """The grasp model of ``obj`` built from keyword options (no configuration):
    :func:`mabgrasp.models.registry.build_model` with ``cfg=None``; a ready model
    is returned as it is (``n_grasps`` and ``seed`` then do not apply)."""
    from mabgrasp.models.registry import build_model

    if isinstance(obj, GraspModel) and not options:
        return obj
    return build_model(obj, None, n_grasps=n_grasps, seed=seed, **options)


def pulls_to_within(
    trace_pulls: np.ndarray, trace_best: np.ndarray, true_pf: np.ndarray, tol: float = 0.03
) -> float:
    """First trace pull count after which the chosen grasp stays within ``tol``
    (relative) of the best true P_F; ``inf`` if it never settles.

    Parameters
    ----------
    trace_pulls : (T,) int
    trace_best : (T,) int
    true_pf : (K,) float
        Ground-truth P_F (brute force).
    """
    best = float(np.max(true_pf))
    ok = true_pf[np.asarray(trace_best)] >= (1.0 - tol) * best
    if not ok[-1]:
        return math.inf
    bad = np.flatnonzero(~ok)
    i = 0 if bad.size == 0 else bad[-1] + 1
    return float(np.asarray(trace_pulls)[i])
