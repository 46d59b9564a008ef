"""What a study of the paper's experiments is: its policies and its configuration."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, fields

from mabgrasp.errors import ConfigError, check_int


@dataclass(frozen=True)
class PolicySpec:
    """A policy as the experiments name it: ``name`` plus keyword arguments."""

    label: str
    name: str
    kwargs: tuple = ()
    horizon: int | None = None

    def __post_init__(self) -> None:
        from mabgrasp.bandits.registry import check_policy_params

        # Bound to the policy's own constructor, as every front end's parameters are.
        check_policy_params(self.name, self.kwargs)

    def make(self):
        from mabgrasp.bandits.registry import build_policy

        return build_policy(self.name, self.kwargs)


#: The correlated-reward policies and Dex-Net 1.0's rule as their baseline.
CORRELATED = ("thompson-corr", "ttts-corr", "dexnet")


def paper_policies(
    gammas=(0.98, 0.99), adaptive_horizon: int | None = None, prune: tuple = ()
) -> tuple:
    """The paper's four policies (Gittins at each ``gamma``) and the best-arm ones.

    ``adaptive_horizon`` caps the runs of the adaptive policies (everything but
    uniform allocation and pruning, which need the longest runs and cost least
    per pull); their curves end there. ``prune`` holds pruning's keyword
    arguments (``period``, ``fraction``).
    """
    h = adaptive_horizon
    specs = [
        PolicySpec("uniform", "uniform"),
        PolicySpec("pruning", "pruning", tuple(prune)),
        PolicySpec("thompson", "thompson", horizon=h),
    ]
    specs += [PolicySpec(f"gittins {g}", "gittins", (("gamma", g),), horizon=h) for g in gammas]
    specs += [PolicySpec(n, n, horizon=h) for n in ("ttts", "bayes-ucb", "kl-lucb")]
    specs += [PolicySpec(n, n, horizon=h) for n in CORRELATED]
    return tuple(specs)


def original_policies(prune: tuple = (("period", 1500), ("fraction", 0.1))) -> tuple:
    """The policies under the ``original`` protocol: the code's uniform
    allocation, pruning (``kehoe.m``: every 1,500 pulls, dropping 10%), Thompson
    sampling and Gittins (gamma = 0.98), then the best-arm policies and the
    code's UCB, all with the same horizon."""
    specs = [
        PolicySpec("uniform", "uniform"),
        PolicySpec("pruning", "pruning", tuple(prune)),
        PolicySpec("thompson", "thompson"),
        PolicySpec("gittins 0.98", "gittins", (("gamma", 0.98),)),
    ]
    specs += [PolicySpec(n, n) for n in ("ttts", "bayes-ucb", "kl-lucb", "halving", "ucb")]
    specs += [PolicySpec(n, n) for n in CORRELATED]
    return tuple(specs)


@dataclass(frozen=True)
class StudyConfig:
    """One set of runs.

    Parameters
    ----------
    runs : int
        Objects (the paper: 100).
    n_grasps : int
        Candidates per object (the paper: 1000).
    horizon : int
        Pulls per policy run.
    truth_samples : int
        Fresh brute-force samples per grasp for ground truth when the table is
        not shared (the paper's code: the same 1,000 samples the policies
        replay, see ``shared_table``).
    refine_arms, refine_samples : int
        The ``refine_arms`` grasps that lead on those samples are estimated
        afresh from ``refine_samples`` more (see :func:`ground_truth`). The
        maximum of K noisy estimates overstates the best P_F (the winner's
        curse: with 1000 samples per grasp by about two standard errors, some
        5% at P_F = 0.5), and it is the denominator of every normalised P_F.
        0 turns it off.
    play_samples : int
        Replayed pulls per arm before live sampling takes over.
    dataset : str or None
        Folder of silhouettes; None uses the built-in shapes.
    seed : int
    uncertainty : tuple
        Overrides of :class:`~mabgrasp.planar.uncertainty.Uncertainty` fields.
    policies : tuple of PolicySpec
    order : {"natural", "misleading"}
        Replay order of the table (``misleading`` is the paper's Fig. 6).
    check_every : int
        Pulls between trace points.
    protocol : {"stated", "original"}
        Builds each run's problem (:mod:`mabgrasp.experiments.setups`).
    shared_table : bool
        The code's sampling: one ``(K, table_samples)`` outcome table replayed
        in order, truth ``(S + 1) / (N + 2)`` on it, the run ends when an arm
        has used its column (:mod:`mabgrasp.experiments.replay`). Off: the
        hybrid replay/live source and fresh truth above.
    table_samples : int
        N of the shared table (the code: 1000).
    init_pulls : int
        Pulls of every arm before the policy decides, counted in t.
    fresh_top : int
        With the shared table, the ``fresh_top`` best grasps on the table (and
        every grasp a policy holds at a checkpoint) are also judged on
        ``table_samples`` fresh samples (0: off).
    """

    runs: int = 100
    n_grasps: int = 1000
    horizon: int = 40_000
    truth_samples: int = 1000
    refine_arms: int = 24
    refine_samples: int = 8000
    play_samples: int = 300
    dataset: str | None = None
    seed: int = 0
    uncertainty: tuple = ()
    policies: tuple = field(default_factory=paper_policies)
    order: str = "natural"
    check_every: int = 100
    protocol: str = "stated"
    shared_table: bool = False
    table_samples: int = 1000
    init_pulls: int = 0
    fresh_top: int = 100

    def __post_init__(self):
        from mabgrasp.experiments.setups import check_protocol

        check_protocol(self.protocol)
        for name, low in (
            ("runs", 1),
            ("n_grasps", 1),
            ("horizon", 1),
            ("truth_samples", 1),
            ("play_samples", 1),
            ("check_every", 1),
            ("refine_arms", 0),
            ("refine_samples", 0),
            ("table_samples", 1),
            ("init_pulls", 0),
            ("fresh_top", 0),
        ):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))
        if self.order not in ("natural", "misleading"):
            raise ConfigError(f"order must be 'natural' or 'misleading', got {self.order!r}")

    def key(self) -> str:
        """Stable text of the resolved configuration, used to reuse cached results.

        Every field a run reads, with defaults filled in: each policy as its
        label, name, :func:`~mabgrasp.bandits.registry.policy_params` (its
        constructor's defaults and derived settings included) and horizon; the
        protocol as its resolved settings (so a changed preset is a changed
        key); and :data:`mabgrasp.version.RESULTS_VERSION`.
        """
        from mabgrasp.bandits.registry import policy_params
        from mabgrasp.version import results_key

        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["policies"] = [
            (p.label, p.name, policy_params(p.name, p.kwargs), p.horizon) for p in self.policies
        ]
        d["protocol"] = (self.protocol, _protocol_text(self.protocol))
        return results_key(repr(sorted(d.items())))


@functools.lru_cache(maxsize=8)
def _protocol_text(protocol: str) -> str:
    """The resolved settings of ``protocol`` as TOML (every default filled in)."""
    from mabgrasp.config.resolve import resolve, to_toml

    return to_toml(resolve(protocol))
