"""What a plan returns: :class:`PlanResult` and its convergence :class:`Trace`.

A module of its own (no numba, no Ray), so the jobs client, the result store
and the CLI read results without importing the planner stack.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from mabgrasp.planning.verify import Verification


@dataclass
class Trace:
    """Convergence trace, one row per check point.

    Attributes
    ----------
    pulls : (T,) int64
    best : (T,) int64
        Best-arm estimate.
    mean, ci_low, ci_high : (T,) float64
        Its posterior mean and 95% interval.
    wall_s : (T,) float64
        Seconds since the start.
    """

    pulls: list = field(default_factory=list)
    best: list = field(default_factory=list)
    mean: list = field(default_factory=list)
    ci_low: list = field(default_factory=list)
    ci_high: list = field(default_factory=list)
    wall_s: list = field(default_factory=list)

    def append(
        self, pulls: int, best: int, mean: float, ci_low: float, ci_high: float, wall_s: float
    ) -> None:
        """Add the row of one check point."""
        self.pulls.append(int(pulls))
        self.best.append(int(best))
        self.mean.append(float(mean))
        self.ci_low.append(float(ci_low))
        self.ci_high.append(float(ci_high))
        self.wall_s.append(float(wall_s))

    def arrays(self) -> dict:
        return {
            "pulls": np.asarray(self.pulls, dtype=np.int64),
            "best": np.asarray(self.best, dtype=np.int64),
            "mean": np.asarray(self.mean, dtype=np.float64),
            "ci_low": np.asarray(self.ci_low, dtype=np.float64),
            "ci_high": np.asarray(self.ci_high, dtype=np.float64),
            "wall_s": np.asarray(self.wall_s, dtype=np.float64),
        }


#: Keys of a printed result that :meth:`PlanResult.from_dict` keeps in ``extra``.
EXTRA_KEYS = (
    "schema",
    "pixel",
    "metric",
    "top",
    "sha256",
    "settings",
    "simulated",
    "candidates",
)


@dataclass
class PlanResult:
    """What a plan returns.

    Attributes
    ----------
    best_arm : int
        Index of the chosen grasp.
    p_f : float
        Its posterior mean probability of force closure.
    ci_low, ci_high : float
        Its 95% credible interval.
    pulls : int
        Samples evaluated.
    wall_s : float
        Wall time of the planning loop.
    decision_s, sampling_s : float
        Time in the policy (and bookkeeping) versus in the reward sampler.
    policy : str
    seed : int
    stop_reason : str
    trace : dict of arrays
        See :class:`Trace`.
    grasp : dict or None
        The chosen grasp's geometry as its model gives it
        (:meth:`~mabgrasp.models.contract.GraspModel.grasp`; planar: ``j1, j2``
        jaw start points and ``contacts`` on the GPIS mean shape, in grid
        units), when the source is a grasp model.
    extra : dict
        Scheme-specific details (the distributed planner puts its own here).
    verified : Verification or None
        Fresh samples of ``best_arm`` and their Clopper-Pearson interval, when
        the plan was asked for them (:mod:`mabgrasp.planning.verify`): unlike
        ``ci_low, ci_high`` (the arm's own pulls, which selection biases
        upward), its coverage holds for the arm the plan chose.
    """

    best_arm: int
    p_f: float
    ci_low: float
    ci_high: float
    pulls: int
    wall_s: float
    decision_s: float
    sampling_s: float
    policy: str
    seed: int
    stop_reason: str
    trace: dict = field(repr=False, default_factory=dict)
    grasp: dict | None = None
    extra: dict = field(default_factory=dict)
    verified: Verification | None = None

    def to_dict(self, *, trace: bool = False) -> dict:
        """Plain JSON-able dict (the CLI's ``--json`` object)."""
        d = asdict(self)
        d["trace"] = {k: np.asarray(v).tolist() for k, v in self.trace.items()} if trace else None
        if not trace:
            d.pop("trace")
        g = d.pop("grasp") or {}
        # A planar grasp without geometry still writes its keys (as None).
        d.update({k: None for k in ("j1", "j2", "contacts")} if not g else g)
        return d

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(**kwargs))

    @classmethod
    def from_dict(cls, d: dict) -> PlanResult:
        """The result :meth:`to_dict` (or ``mabgrasp plan --json``) wrote.

        The grasp's geometry is whatever keys the model's
        :meth:`~mabgrasp.models.contract.GraspModel.grasp` gave (planar jaws,
        a 3D pose, another model's own): every key that is neither a field
        nor one of :data:`EXTRA_KEYS`.
        """
        d = dict(d)
        trace = d.pop("trace", None) or {}
        # Schema 2's additions (the model's frames), the provenance and physics
        # check of plan --json (mabgrasp.cli.simulate_cmd) and a candidate sampler's
        # shortfall (mabgrasp.planning.output.candidate_counts) ride along in extra.
        extra = dict(d.pop("extra", None) or {})
        extra.update({k: d.pop(k) for k in EXTRA_KEYS if k in d})
        verified = d.pop("verified", None)
        # What is left beyond the fields is the model's grasp geometry (planar
        # j1, j2, contacts; a 3D pose, contacts and normals): to_dict's inverse.
        grasp = {k: d.pop(k) for k in list(d) if k not in _FIELDS}
        if verified is not None:
            verified = Verification(**verified)
        return cls(
            **d,
            trace={k: np.asarray(v) for k, v in trace.items()},
            extra=extra,
            verified=verified,
            grasp=grasp if any(v is not None for v in grasp.values()) else None,
        )


#: PlanResult's own fields.
_FIELDS = frozenset(f.name for f in fields(PlanResult))
