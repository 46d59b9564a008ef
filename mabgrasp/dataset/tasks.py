"""Planning a dataset, one object at a time: the unit of work and its messages.

An object is one shape file (or built-in shape name). Its unit of work is the
whole front half of the pipeline (silhouette, observation, GPIS, candidates)
plus the serial plan, the fastest path for one object: at K = 1000 and 10,000
pulls it takes about half a second, hundreds of times a Ray call's cost, so
objects are what the distributed engine (:mod:`mabgrasp.distributed.objects`)
spreads over a cluster.

Every object is planned with the same :class:`PlanConfig` (seed included), so
its answer depends on its file and the config only: the same on any worker, in
any order, after any retry. Nothing here imports Ray.

Messages between the driver and the workers are the frozen dataclasses
:class:`ObjectTask` (driver to worker) and :class:`ObjectOutcome` (back).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import socket
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from mabgrasp.errors import ConfigError, check_bool, check_int, check_real, one_line

__all__ = [
    "PlanConfig",
    "ObjectTask",
    "ObjectOutcome",
    "plan_object",
    "file_sha256",
    "expand_paths",
    "make_task",
    "failed_result",
]

#: Longest error message kept in an outcome (one line).
_MAX_ERROR = 300
_RULES = ("interval", "separation")


@dataclass(frozen=True)
class PlanConfig:
    """How every object of a dataset is planned (the ``mabgrasp plan`` options).

    Parameters
    ----------
    policy : str
        One of ``mabgrasp.bandits.POLICY_NAMES``.
    n_grasps : int
        Candidate grasps ``K`` per object.
    max_pulls : int
        Pull budget ``T_s`` per object.
    epsilon : float or None
        Also stop by ``rule`` at this width, in (0, 1).
    rule : {"interval", "separation"}
    policy_params : mapping or tuple of (key, value) pairs
        The policy's own constructor parameters (``{name: value}``), checked
        against its signature; stored sorted as pairs.
    seed : int
        Seeds the problem, the sampler and the policy of every object.
    grid_size : int
        Workspace size ``M``.
    crn : bool
        Common random numbers in the sampler.
    settings : dict, optional
        The whole resolved configuration (protocol, observation, GPIS,
        candidates, uncertainty, policy, stopping) as ``mabgrasp config show``
        prints it, parsed; when given it decides every object's problem and
        plan, and the fields above are its summary (:meth:`from_resolved`).
    """

    policy: str = "thompson"
    n_grasps: int = 1000
    max_pulls: int = 10_000
    epsilon: float | None = None
    rule: str = "interval"
    policy_params: tuple = ()
    seed: int = 0
    grid_size: int = 40
    crn: bool = True
    settings: dict | None = None

    @classmethod
    def from_resolved(cls, cfg) -> PlanConfig:
        """The plan config of a :class:`~mabgrasp.config.resolve.ResolvedConfig`
        (its ``[execution]`` left out: a dataset plans every object serially)."""
        import dataclasses
        import tomllib

        from mabgrasp.config.resolve import ExecutionSettings, to_toml

        cfg = dataclasses.replace(cfg, execution=ExecutionSettings())
        p, stop = cfg.protocol, cfg.stopping
        return cls(
            policy=cfg.policy.name,
            n_grasps=p.problem.n_grasps,
            max_pulls=stop.max_pulls,
            epsilon=stop.epsilon or None,
            rule=stop.rule,
            policy_params=cfg.policy.params,
            seed=p.problem.seed,
            grid_size=p.problem.grid_size,
            crn=p.sampling.crn,
            settings=tomllib.loads(to_toml(cfg)),
        )

    def __post_init__(self) -> None:
        from mabgrasp.bandits.registry import POLICY_NAMES
        from mabgrasp.config.resolve import PolicySettings

        if self.policy not in POLICY_NAMES:
            raise ConfigError(
                f"policy must be one of {', '.join(POLICY_NAMES)}, got {self.policy!r}"
            )
        # The policy's own signature checks its parameters (one rule for every front end).
        params = PolicySettings(self.policy, self.policy_params).params
        object.__setattr__(self, "policy_params", params)
        for name, low in (("n_grasps", 1), ("max_pulls", 1), ("seed", None), ("grid_size", 8)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))
        if self.epsilon is not None:
            object.__setattr__(
                self,
                "epsilon",
                check_real("epsilon", self.epsilon, 0.0, 1.0, low_open=True, high_open=True),
            )
        if self.rule not in _RULES:
            raise ConfigError(f"rule must be 'interval' or 'separation', got {self.rule!r}")
        check_bool("crn", self.crn)

    def to_dict(self) -> dict:
        """The fields as plain JSON values (``policy_params`` as a table)."""
        d = asdict(self)
        d["policy_params"] = dict(self.policy_params)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PlanConfig:
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ConfigError(f"unknown plan config keys: {', '.join(sorted(unknown))}")
        return cls(**d)

    def resolved(self):
        """The :class:`~mabgrasp.config.resolve.ResolvedConfig` every object is planned
        with: ``settings`` when given, else the stated protocol with the summary
        fields applied."""
        from mabgrasp.config.resolve import resolve

        if self.settings is not None:
            return resolve(file=self.settings)
        return resolve(
            "stated",
            overrides={
                "problem": {
                    "n_grasps": self.n_grasps,
                    "seed": self.seed,
                    "grid_size": self.grid_size,
                },
                "sampling": {"crn": self.crn},
                "policy": {"name": self.policy, "params": dict(self.policy_params)},
                "stopping": {
                    "max_pulls": self.max_pulls,
                    "epsilon": self.epsilon or 0.0,
                    "rule": self.rule,
                },
            },
        )

    def hash(self) -> str:
        """SHA-256 (hex) of what every object's answer depends on, besides its file.

        The canonical JSON of the resolved configuration (every setting, the
        defaults filled in), the policy's parameters with its constructor's
        defaults and the protocol's settings it takes
        (:func:`~mabgrasp.config.build.configured_policy_params`) and
        :data:`mabgrasp.version.RESULTS_VERSION`: a stored result is reused only
        for exactly this configuration under this results version. (The package
        version is left out: it did not move with declared changes of results.)
        """
        cached = self.__dict__.get("_hash")
        if cached is not None:
            return cached
        import dataclasses

        from mabgrasp.config.build import configured_policy_params
        from mabgrasp.config.resolve import ExecutionSettings, PolicySettings, to_toml
        from mabgrasp.version import RESULTS_VERSION

        resolved = self.resolved()
        # The policy enters through its parameters with every default filled in,
        # so an explicit default is the default; [execution] does not enter (each
        # object is planned serially, whatever a file's scheme says).
        bare = dataclasses.replace(
            resolved, policy=PolicySettings(resolved.policy.name), execution=ExecutionSettings()
        )
        text = json.dumps(
            {
                "resolved": to_toml(bare),
                "policy": repr(configured_policy_params(resolved)),
                "results_version": RESULTS_VERSION,
            },
            sort_keys=True,
            separators=(",", ":"),
        )
        h = hashlib.sha256(text.encode()).hexdigest()
        object.__setattr__(self, "_hash", h)  # a cache, not a field: equality is unchanged
        return h


@dataclass(frozen=True)
class ObjectTask:
    """One object to plan (driver to worker).

    Attributes
    ----------
    index : int
        Position in the driver's input order.
    path : str
        Shape file (absolute) or built-in shape name: the object's key.
    sha256 : str
        Of the file's bytes ("" for a built-in shape or an unreadable file).
    config : PlanConfig
    """

    index: int
    path: str
    sha256: str
    config: PlanConfig


@dataclass(frozen=True)
class ObjectOutcome:
    """What planning one object gave (worker to driver).

    Attributes
    ----------
    task : ObjectTask
    result : dict or None
        :meth:`PlanResult.to_dict` of the plan (None when it failed).
    error_type, error : str
        Exception type and one-line message when it failed ("" otherwise).
    wall_s : float
        Seconds the whole object took on the worker (shape, GPIS, plan).
    node : str
        Ray node id of the worker (or this host's name outside Ray).
    pid : int
        Worker process id.
    host : str
        Host name of the worker's machine ("" when unknown): two runs on one
        machine are one node to a summary, whatever their Ray node ids.
    """

    task: ObjectTask
    result: dict | None
    error_type: str
    error: str
    wall_s: float
    node: str
    pid: int
    host: str = ""

    @property
    def ok(self) -> bool:
        return self.result is not None


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 (hex) of a file's bytes; "" when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return ""
    return h.hexdigest()


def expand_paths(specs) -> list[str]:
    """Object keys of ``specs``, folders with their subfolders:
    :func:`mabgrasp.models.registry.expand_inputs` with ``recursive=True``."""
    from mabgrasp.models.registry import expand_inputs

    return expand_inputs(specs, recursive=True)


def make_task(index: int, path: str, config: PlanConfig) -> ObjectTask:
    """The task of one object (reads the file once for its hash)."""
    p = Path(path)
    return ObjectTask(
        index=int(index),
        path=str(path),
        sha256=file_sha256(p) if p.is_file() else "",
        config=config,
    )


def plan_object(task: ObjectTask, node: str | None = None) -> ObjectOutcome:
    """Plan one object in this process.

    Any exception of the object (an unreadable or corrupt image, an unusable
    silhouette, ...) becomes an outcome with ``error_type`` and a one-line
    ``error``, so that one bad file never stops a dataset.

    BLAS runs on one thread here (the GPIS fit): a multi-threaded GEMM sums in
    another order and moves the GPIS mean in its last bits, and the answer of
    an object must not depend on the thread count of the process that plans
    it (a Ray worker gets one, a plain process all cores). Objects, not
    threads, fill the cores.

    Parameters
    ----------
    task : ObjectTask
    node : str, optional
        Name recorded as the worker node (default: this host's name).
    """
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    result = None
    err_type = err = ""
    try:
        with threadpool_limits(1):
            result = _plan(task.path, task.config)
    except Exception as exc:  # every per-object failure is reported, never raised
        err_type = type(exc).__name__
        err = one_line(str(exc) or err_type, _MAX_ERROR)
    return ObjectOutcome(
        task=task,
        result=result,
        error_type=err_type,
        error=err,
        wall_s=time.perf_counter() - t0,
        node=node or socket.gethostname(),
        pid=os.getpid(),
        host=socket.gethostname(),
    )


def _plan(spec: str, cfg: PlanConfig) -> dict:
    from mabgrasp.config.build import plan_configured
    from mabgrasp.planning.output import plan_json

    resolved = cfg.resolved()
    problem, result, posterior = plan_configured(resolved, spec)
    return plan_json(problem, result, posterior)


def failed_result(shape: str, error_type: str, error: str, *, policy: str = "", seed: int = 0):
    """A :class:`~mabgrasp.planning.result.PlanResult` marking a failed object.

    ``best_arm`` is -1, the probabilities are NaN, ``stop_reason`` is
    ``"failed"`` and ``extra`` holds ``shape``, ``error_type`` and ``error``.
    """
    from mabgrasp.planning.result import PlanResult

    nan = math.nan
    return PlanResult(
        best_arm=-1,
        p_f=nan,
        ci_low=nan,
        ci_high=nan,
        pulls=0,
        wall_s=0.0,
        decision_s=0.0,
        sampling_s=0.0,
        policy=policy,
        seed=int(seed),
        stop_reason="failed",
        extra={"shape": shape, "error_type": error_type, "error": error},
    )
