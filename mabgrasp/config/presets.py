"""Named, frozen experimental protocols: ``stated`` and ``original``.

A :class:`Protocol` fixes everything that decides a result: how the object is
observed, the GPIS, the candidate grasps, the uncertainty, how pulls are
sampled, where the ground truth comes from and the experiment-level settings
(horizon, initial pulls, pruning period).

``stated``
    Laskey et al. (CASE 2015) as the paper's text reads: mabgrasp's defaults.
``original``
    What the MATLAB code behind the paper's figures did (jeffmahler/GPIS,
    commits 3d25aa9, fcc3984, 38a95ae), as ``../shared/paper-protocol.md``
    describes it: the quadtree observation model with a block occlusion, a
    zero-mean GPIS truncated at +/-5 cells and conditioned on the SDF's
    gradient at the observed points too, the code's diagonal candidates
    shared by every shape, the code's shape standardisation (principal axes,
    farthest point at 7/16 M, blur), no approach noise, pose covariance
    diag(1, 1, 0.03), friction uniform on [0.5, 0.9], a shared 1000-sample
    outcome table that is also the ground truth, every arm pulled once first
    and pruning every 1,500 pulls.

Use :func:`get_protocol` for the objects and :func:`build_problem` to build a
grasp problem under one; :mod:`mabgrasp.config.resolve` layers a TOML file and
command-line flags over them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from mabgrasp.errors import ConfigError, check_bool, check_int
from mabgrasp.planar.gpis import GPISConfig
from mabgrasp.planar.grasps import CandidateConfig
from mabgrasp.planar.observation import ObservationConfig
from mabgrasp.planar.standardise import ShapeConfig, standardise
from mabgrasp.planar.uncertainty import Uncertainty

#: Ground-truth sources.
TRUTH_SOURCES = ("table", "fresh")


@dataclass(frozen=True)
class ProblemSettings:
    """The grasp problem's size.

    Parameters
    ----------
    n_grasps : int
        Candidate grasps ``K`` (the paper: 1000).
    grid_size : int
        Workspace side ``M`` in cells (the paper: 40).
    jaw_width : float
        Gripper opening ``w_g`` in cells; 0 means ``M`` (the whole workspace).
    seed : int
        Seeds the observation, the candidates (unless shared) and the samples.
    """

    n_grasps: int = 1000
    grid_size: int = 40
    jaw_width: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_grasps", check_int("n_grasps", self.n_grasps, 1))
        object.__setattr__(self, "grid_size", check_int("grid_size", self.grid_size, 8))
        object.__setattr__(self, "seed", check_int("seed", self.seed))
        w = self.jaw_width
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w) or w < 0:
            raise ConfigError(f"jaw_width must be a finite number >= 0, got {w!r}")
        object.__setattr__(self, "jaw_width", float(w))


@dataclass(frozen=True)
class SamplingSettings:
    """How pulls are sampled.

    Parameters
    ----------
    crn : bool
        Common random numbers: pull ``j`` of every arm sees the same shape and
        pose sample (the code's shared samples).
    table_samples : int
        ``N > 0``: experiments draw one shared ``N x K`` outcome table (``N``
        (shape, pose) samples shared by every grasp) and replay each arm's
        column in order; a run ends when an arm has used all ``N`` (the code:
        1000). 0: experiments replay a short table and then sample live.
    play_samples : int
        With ``table_samples = 0``: replayed pulls per arm before live
        sampling takes over.
    """

    crn: bool = True
    table_samples: int = 0
    play_samples: int = 300

    def __post_init__(self) -> None:
        check_bool("crn", self.crn)
        object.__setattr__(self, "table_samples",
                           check_int("table_samples", self.table_samples, 0))
        object.__setattr__(self, "play_samples", check_int("play_samples", self.play_samples, 1))


@dataclass(frozen=True)
class TruthSettings:
    """Where an experiment's ground-truth P_F of every grasp comes from.

    Parameters
    ----------
    source : {"table", "fresh"}
        ``"table"``: ``(S + 1) / (N + 2)`` over the same ``N`` table samples
        the policies replay (the code; the winner's curse is then shared with
        the policies). ``"fresh"``: brute force on samples the policies never
        see.
    fresh_samples : int
        Fresh samples per grasp for the fresh truth, which experiments also
        report beside a table truth.
    refine_arms, refine_samples : int
        The ``refine_arms`` leaders on the fresh samples are re-estimated from
        ``refine_samples`` more (0 turns it off).
    """

    source: str = "fresh"
    fresh_samples: int = 1000
    refine_arms: int = 24
    refine_samples: int = 8000

    def __post_init__(self) -> None:
        if self.source not in TRUTH_SOURCES:
            raise ConfigError(
                f"source must be one of {', '.join(TRUTH_SOURCES)}, got {self.source!r}")
        object.__setattr__(self, "fresh_samples", check_int("fresh_samples", self.fresh_samples, 1))
        object.__setattr__(self, "refine_arms", check_int("refine_arms", self.refine_arms, 0))
        object.__setattr__(self, "refine_samples",
                           check_int("refine_samples", self.refine_samples, 0))


@dataclass(frozen=True)
class ExperimentSettings:
    """Settings of a policy run.

    Parameters
    ----------
    horizon : int
        Pulls per policy run, for every policy (the code: 40,000).
    init_pulls : int
        Every arm is pulled this many times first, and those pulls count in
        ``t`` (the planner's ``init_pulls``; the code: 1).
    prune_period : int
        Iterative pruning drops its worst survivors every this many pulls (the
        paper's text: 1000; the code: 1500).
    prune_fraction : float
        Fraction dropped each time, in (0, 1) (both: 0.1).
    """

    horizon: int = 40_000
    init_pulls: int = 0
    prune_period: int = 1000
    prune_fraction: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon", check_int("horizon", self.horizon, 1))
        object.__setattr__(self, "init_pulls", check_int("init_pulls", self.init_pulls, 0))
        object.__setattr__(self, "prune_period", check_int("prune_period", self.prune_period, 1))
        f = self.prune_fraction
        if isinstance(f, bool) or not isinstance(f, int | float) or not 0.0 < f < 1.0:
            raise ConfigError(f"prune_fraction must be in (0, 1), got {f!r}")
        object.__setattr__(self, "prune_fraction", float(f))


@dataclass(frozen=True)
class Protocol:
    """One complete, frozen configuration of the pipeline.

    Attributes
    ----------
    name : str
    description : str
    problem : ProblemSettings
    shape : ShapeConfig
        Standardisation applied to the placed shape before it is observed.
    observation : ObservationConfig
    gpis : GPISConfig
    candidates : CandidateConfig
    uncertainty : Uncertainty
    sampling : SamplingSettings
    truth : TruthSettings
    experiment : ExperimentSettings
    """

    name: str
    description: str = ""
    problem: ProblemSettings = field(default_factory=ProblemSettings)
    shape: ShapeConfig = field(default_factory=ShapeConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    gpis: GPISConfig = field(default_factory=GPISConfig)
    candidates: CandidateConfig = field(default_factory=CandidateConfig)
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    sampling: SamplingSettings = field(default_factory=SamplingSettings)
    truth: TruthSettings = field(default_factory=TruthSettings)
    experiment: ExperimentSettings = field(default_factory=ExperimentSettings)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name in ("name", "description"):
                if not isinstance(getattr(self, f.name), str):
                    raise ConfigError(f"{f.name} must be a string")
                continue
            want = type(f.default_factory())
            if not isinstance(getattr(self, f.name), want):
                raise ConfigError(f"{f.name} must be a {want.__name__}")

    def replace(self, **sections) -> Protocol:
        """A copy with whole sections replaced (``dataclasses.replace``)."""
        return dataclasses.replace(self, **sections)

    def build_problem(self, shape, *, n_grasps: int | None = None, seed: int | None = None):
        """Standardise ``shape`` (``self.shape``), observe it, fit its GPIS and draw
        the candidates under this protocol.

        Parameters
        ----------
        shape : Shape
            As placed by :mod:`mabgrasp.planar.shapes`, on a grid of side
            ``problem.grid_size``.
        n_grasps, seed : int, optional
            Override ``problem.n_grasps`` and ``problem.seed``.

        Returns
        -------
        GraspProblem
        """
        from mabgrasp.planar.problem import build_problem

        p = self.problem
        return build_problem(
            standardise(shape, self.shape), n_grasps=p.n_grasps if n_grasps is None else n_grasps,
            seed=p.seed if seed is None else seed, uncertainty=self.uncertainty,
            observation=self.observation, gpis=self.gpis, candidates=self.candidates,
            jaw_width=p.jaw_width or None,
        )


def _code_uncertainty() -> Uncertainty:
    """The code's noise: no approach noise, pose covariance diag(1, 1, 0.03)
    (cells^2, rad^2; ``sigma_t``/``sigma_phi`` carry the same marginals),
    friction ``0.5 + 0.4 U(0, 1)`` per (grasp, sample); the pose rotates about the
    grid centre, as ``imrotate`` turned the sampled SDF image (then ``imtranslate``)."""
    return Uncertainty(sigma_psi=0.0, sigma_y=0.0, sigma_t=1.0, sigma_phi=math.sqrt(0.03),
                       friction="uniform", mu_low=0.5, mu_high=0.9,
                       pose_cov=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.03)),
                       pose_center="grid")


def _stated() -> Protocol:
    return Protocol(
        name="stated",
        description="Laskey et al. (CASE 2015) as the text reads (mabgrasp's defaults).",
    )


def _original() -> Protocol:
    return Protocol(
        name="original",
        description=("What the MATLAB code behind the paper's figures did "
                     "(jeffmahler/GPIS 3d25aa9/fcc3984/38a95ae; ../shared/paper-protocol.md)."),
        shape=ShapeConfig(standardise=True),
        observation=ObservationConfig(model="quadtree", block=(12.0, 38.5)),
        gpis=GPISConfig(length_scale=math.exp(2.0) / 2.0, signal_var=0.25, prior="zero",
                        truncation=5.0, gradients=True),
        candidates=CandidateConfig(generator="gaussian", center_sd=5.0, center_offset=-0.5,
                                   diagonal=True, shared=True, seed=500),
        uncertainty=_code_uncertainty(),
        sampling=SamplingSettings(crn=True, table_samples=1000),
        truth=TruthSettings(source="table", fresh_samples=1000, refine_arms=0),
        experiment=ExperimentSettings(horizon=40_000, init_pulls=1, prune_period=1500,
                                      prune_fraction=0.1),
    )


_BUILDERS = {"stated": _stated, "original": _original}

#: Names of the protocols, in the order the CLI lists them.
PROTOCOL_NAMES = tuple(_BUILDERS)


def get_protocol(name: str | Protocol) -> Protocol:
    """The protocol called ``name`` (a :class:`Protocol` is returned as is).

    Raises
    ------
    ConfigError
        For an unknown name; the message lists the valid ones.
    """
    if isinstance(name, Protocol):
        return name
    if not isinstance(name, str) or name not in _BUILDERS:
        raise ConfigError(f"unknown protocol {name!r}; choose from {', '.join(PROTOCOL_NAMES)}")
    return _BUILDERS[name]()


def build_problem(shape, protocol: str | Protocol = "stated", *, n_grasps: int | None = None,
                  seed: int | None = None):
    """Build a grasp problem for ``shape`` under a protocol.

    Parameters
    ----------
    shape : Shape or str
        A Shape, or anything :func:`mabgrasp.planar.shapes.resolve_shape` takes
        (resolved on the protocol's grid).
    protocol : str or Protocol
        ``"stated"`` (default) or ``"original"``.
    n_grasps, seed : int, optional
        Override the protocol's.

    Returns
    -------
    GraspProblem
    """
    from mabgrasp.planar.shapes import Shape, resolve_shape

    proto = get_protocol(protocol)
    if not isinstance(shape, Shape):
        shape = resolve_shape(shape, grid_size=proto.problem.grid_size)
    return proto.build_problem(shape, n_grasps=n_grasps, seed=seed)
