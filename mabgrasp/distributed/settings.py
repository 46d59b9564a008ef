"""Settings of a distributed plan, and the reward source it runs on."""

from __future__ import annotations

from dataclasses import dataclass

from mabgrasp.errors import ConfigError, check_int, check_real
from mabgrasp.planning.planner import build_stopping
from mabgrasp.rng import check_seed

SCHEMES = ("batch", "split")
#: Default pulls between coordinator syncs in the batch scheme: a sync costs
#: about a millisecond of Ray round trip, a round of 8 pulls tens of microseconds.
SYNC_PULLS = 64


@dataclass(frozen=True)
class DistributedConfig:
    """Settings of a distributed plan (validated on construction).

    Attributes
    ----------
    scheme : {"batch", "split"}
    workers : int
        Worker actors (``num_cpus=1`` each), ``>= 1``: sample workers of the
        batch scheme and brute force; the split scheme's subsets sample their
        own arms on ``min(M, workers)`` of them (subset ``s`` on worker
        ``s mod W``; the answer does not depend on ``W``).
    arms_per_round : int
        ``M``: arms drawn per round (batch) or number of subsets (split);
        ``1 <= M <= K`` (checked against ``K`` by :func:`plan_distributed`).
    max_pulls : int
        Total pull budget, contest included.
    epsilon : float, optional
        Also stop by Eq. 5 (or separation) at this width.
    rule : {"interval", "separation"}
    seed : int
    rounds_in_flight : int
        Rounds pipelined (default 2). Batch scheme: 1 = plain batch law; with
        more, the schedule-based policies (pruning, halving) also see rewards
        one round late. Split scheme: rounds queued at each subset, so it
        starts the next as it finishes one; the rounds in flight when a
        stopping rule fires still run (results under a budget alone do not
        depend on it).
    sync_every : int, optional
        Batch scheme: rounds per coordinator sync (stopping check and trace
        row); default ``ceil(64 / M)``.
    round_pulls : int, optional
        Split scheme: pulls per round over all subsets (a sync, a stopping
        check and a trace row each); default
        ``max(2 M sub_batch, M min_round_pulls, budget / 25)``.
    min_round_pulls : int
        Split scheme, default rounds: at least this many pulls per subset a
        round (default 500). The driver spends milliseconds a round (two
        submissions, a wait, a get, a sync); a subset's round must carry more
        work than that or the subsets wait for the driver (the measurement is
        in ``docs/benchmarks.md``, ``experiments/bench_distributed.py --only
        overhead``). Fewer rounds mean coarser stopping checks: a rule fires at
        most two rounds late (one round in flight, one for the verdict).
    sub_batch : int, optional
        Split scheme: arms a subset draws per decision;
        default ``max(32, n_s // 32)`` for subsets of ``n_s`` arms (see
        :meth:`sub_batch_for`).
    contest_fraction : float
        Split scheme: share of ``max_pulls`` reserved for the final contest of
        the ``M`` leaders, in [0, 0.5].
    min_batch_s : float
        A round is split across workers only into batches that run at least
        this long (at the per-sample cost the pool has measured).
    target_batch_samples : int
        Brute force: samples per batch (about 30 ms of work at 2 us a sample).
    max_in_flight_per_worker : int
    recovery_timeout_s : float
        How long to wait for a dead worker or subset actor to come back.
    setup_timeout_s : float
        How long actor creation and warm-up may take.
    """

    scheme: str = "batch"
    workers: int = 2
    arms_per_round: int = 8
    max_pulls: int = 10_000
    epsilon: float | None = None
    rule: str = "interval"
    seed: int = 0
    rounds_in_flight: int = 2
    sync_every: int | None = None
    round_pulls: int | None = None
    min_round_pulls: int = 500
    sub_batch: int | None = None
    contest_fraction: float = 0.05
    min_batch_s: float = 0.005
    target_batch_samples: int = 16384
    max_in_flight_per_worker: int = 2
    recovery_timeout_s: float = 120.0
    setup_timeout_s: float = 120.0

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"scheme must be 'batch' or 'split', got {self.scheme!r}")
        for name, low, optional in (
                ("workers", 1, False), ("arms_per_round", 1, False), ("max_pulls", 1, False),
                ("rounds_in_flight", 1, False), ("min_round_pulls", 1, False),
                ("sync_every", 1, True), ("round_pulls", 1, True), ("sub_batch", 1, True),
                ("target_batch_samples", 1, False), ("max_in_flight_per_worker", 1, False)):
            v = getattr(self, name)
            if not (optional and v is None):
                object.__setattr__(self, name, check_int(name, v, low))
        object.__setattr__(self, "seed", check_seed(self.seed))
        object.__setattr__(self, "contest_fraction",
                           check_real("contest_fraction", self.contest_fraction, 0.0, 0.5))
        for name in ("recovery_timeout_s", "setup_timeout_s", "min_batch_s"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), 0.0,
                                                      low_open=True))
        # build_stopping validates epsilon and rule.
        build_stopping(self.max_pulls, self.epsilon, self.rule)

    def sub_batch_for(self, n_s: int) -> int:
        """Arms per decision in a subset of ``n_s`` arms.

        A pool call costs about a millisecond of Ray round trip beside 2 us a
        sample, so a decision of 32 arms is call-bound. Larger subsets take
        larger decisions, 1/32 of the subset: batch draws of a Thompson policy
        lose little to the delayed feedback (Kandasamy et al., "Parallelised
        Bayesian optimisation via Thompson sampling", AISTATS 2018, bound the
        regret of batch Thompson sampling within a constant factor of the
        sequential one), and a decision over 1/32 of the arms still leaves
        most of them undrawn. Subsets up to 1,055 arms keep 32; the default
        is a function of the subset size only, so runs stay reproducible.
        """
        if self.sub_batch is not None:
            return self.sub_batch
        return max(32, int(n_s) // 32)

    def check_arms(self, n_arms: int) -> None:
        """Raise ConfigError unless ``arms_per_round <= K``."""
        if self.arms_per_round > n_arms:
            what = "subsets" if self.scheme == "split" else "arms per round"
            raise ConfigError(f"arms_per_round ({what}) must be in [1, {n_arms}] "
                              f"for {n_arms} arms, got {self.arms_per_round}")


def resolve_source(problem, *, seed: int = 0, crn: bool = True, source=None):
    """The reward source of ``problem``.

    Parameters
    ----------
    problem : GraspModel or reward source
        A grasp model (:class:`~mabgrasp.models.contract.GraspModel`) gives
        ``problem.sampler(seed, crn=crn)``; anything else with ``n_arms`` and
        ``pull(arms, pulls)`` (a :class:`~mabgrasp.models.contract.RewardSource`,
        e.g. BernoulliArms or an OutcomeTable) is used as it is.
    source : reward source, optional
        Overrides ``problem``.
    """
    from mabgrasp.models.contract import GraspModel

    src = source if source is not None else problem
    if source is None and isinstance(problem, GraspModel):
        src = problem.sampler(seed, crn=crn)
    # A message naming the mistake beats an AttributeError deep in a round.
    if not (hasattr(src, "n_arms") and callable(getattr(src, "pull", None))):
        raise ConfigError(f"expected a GraspModel or a reward source with n_arms and pull(), "
                          f"got {type(src).__name__}")
    n = int(src.n_arms)
    if n < 1:
        raise ConfigError("the reward source has no arms")
    return src
