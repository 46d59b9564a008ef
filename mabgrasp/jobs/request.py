"""A plan request for a job: its arguments checked as ``mabgrasp plan`` would
parse them, the shape located and staged into the job's working dir, and the
entrypoint command."""

from __future__ import annotations

import argparse
import contextlib
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from mabgrasp.cli.plan_args import ArgumentParser as _CliParser
from mabgrasp.errors import ConfigError, ShapeError, check_int, check_real

# Stands in for the shape while locating it among the plan arguments.
_PROBE = "\0mabgrasp-shape\0"

#: The name a ``--config`` file is shipped under, in the job's working dir.
STAGED_CONFIG = "mabgrasp-config.toml"


@dataclass(frozen=True)
class PlanRequest:
    """The arguments of one ``mabgrasp plan`` run, as :meth:`Client.submit` takes them.

    Attributes
    ----------
    shape : str
        Image or mesh file, folder of them, built-in shape name, or a path on
        the cluster.
    policy : str
        One of ``mabgrasp.bandits.registry.POLICY_NAMES``.
    grasps : int
        Candidate grasps ``K``.
    max_pulls : int
        Pull budget ``T_s``.
    epsilon : float, optional
        Also stop by the stopping rule at this width, in (0, 1).
    seed : int
    policy_params : mapping or tuple of (key, value) pairs
        The policy's own constructor parameters, checked here against its
        signature (:func:`~mabgrasp.bandits.registry.check_policy_params`) and
        passed as ``--policy-param KEY=VALUE``; stored sorted as pairs.
    extra_args : tuple of str
        More ``mabgrasp plan`` options, e.g. ``("--grid", "50")``.
    """

    shape: str
    policy: str = "thompson"
    grasps: int = 1000
    max_pulls: int = 10_000
    epsilon: float | None = None
    seed: int = 0
    policy_params: tuple = ()
    extra_args: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from mabgrasp.bandits.registry import POLICY_NAMES as POLICIES

        if not isinstance(self.shape, str) or not self.shape:
            raise ConfigError(f"shape must be a non-empty string, got {self.shape!r}")
        if self.policy not in POLICIES:
            raise ConfigError(f"policy must be one of {', '.join(POLICIES)}, got {self.policy!r}")
        from mabgrasp.config.resolve import PolicySettings

        params = PolicySettings(self.policy, self.policy_params).params
        object.__setattr__(self, "policy_params", params)
        # Stored as ints: they become command-line arguments of the job.
        for name, low in (("grasps", 1), ("max_pulls", 1), ("seed", None)):
            object.__setattr__(self, name, check_int(name, getattr(self, name), low))
        if self.epsilon is not None:
            check_real("epsilon", self.epsilon, 0.0, 1.0, low_open=True, high_open=True)
        if not all(isinstance(a, str) for a in self.extra_args):
            raise ConfigError(f"extra_args must be strings, got {self.extra_args!r}")

    def argv(self) -> list[str]:
        """The ``mabgrasp plan`` arguments (without ``plan``)."""
        out = [
            self.shape,
            "--policy",
            self.policy,
            "--grasps",
            str(self.grasps),
            "--max-pulls",
            str(self.max_pulls),
            "--seed",
            str(self.seed),
        ]
        if self.epsilon is not None:
            out += ["--epsilon", repr(float(self.epsilon))]
        from mabgrasp.config.resolve import toml_value

        for key, value in self.policy_params:
            out += ["--policy-param", f"{key}={toml_value(value)}"]
        return out + list(self.extra_args)


class _ArgvParser(_CliParser):
    # Library code: report bad plan arguments as ConfigError instead of exiting.
    def error(self, message):
        raise ConfigError(f"plan arguments: {message}")


def _plan_parser() -> argparse.ArgumentParser:
    from mabgrasp.cli.plan_args import add_plan_arguments

    p = _ArgvParser(prog="mabgrasp plan", add_help=False)
    add_plan_arguments(p)
    return p


def parse_plan_argv(argv: Sequence[str]) -> argparse.Namespace:
    """Check ``mabgrasp plan`` arguments (SHAPE and options) as a job would get them.

    Parameters
    ----------
    argv : sequence of str
        Without the leading ``plan``.

    Returns
    -------
    argparse.Namespace
        As ``mabgrasp plan`` parses them.

    Raises
    ------
    ConfigError
        Arguments ``plan`` would reject, or ``--plot`` (its picture would stay in
        the job's discarded working dir).
    ShapeError
        SHAPE is neither a built-in shape nor a file or folder on this machine.
    """
    args = _plan_parser().parse_args([str(a) for a in argv])
    _one_shape(args)
    check_shape_here(args)
    check_job_args(args)
    return args


def check_job_args(args: argparse.Namespace) -> None:
    """Refuse the parsed plan options a job cannot honour (``--out``, ``--plot``),
    and read a ``--config`` file here: a bad one is a ConfigError now, not a
    failed job (the file is shipped with the job, see :func:`staged_argv`)."""
    if args.config is not None:
        from mabgrasp.cli.config_cmd import resolve_args

        resolve_args(args)
    if args.retry_failed:
        raise ConfigError(
            "--retry-failed is not supported for submitted jobs: it retries "
            "the failures of an --out file, which stays local"
        )
    if args.out is not None:
        raise ConfigError(
            "--out is not supported for submitted jobs: the file would stay "
            "in the job's working dir; read the results with `mabgrasp result`"
        )
    if args.plot is not None:
        raise ConfigError(
            "--plot is not supported for submitted jobs: the picture would "
            "stay in the job's working dir; plot the result locally"
        )


def plan_scheme(args: argparse.Namespace) -> str:
    """The execution scheme (``serial``, ``batch``, ``split``) parsed plan
    arguments resolve to, their ``--config`` file included."""
    from mabgrasp.cli.config_cmd import resolve_args

    return resolve_args(args).execution.scheme


def staged_argv(argv: Sequence[str], at: int, spec: str, config: str | None) -> list[str]:
    """The job's plan arguments: ``argv`` with the SHAPE token (index ``at``)
    replaced by its name inside the job, and, with a ``config`` file, a
    ``--config`` naming its shipped copy (:data:`STAGED_CONFIG`). The last
    ``--config`` wins, so it goes last, but before any ``--`` (options after it
    would be read as positionals)."""
    out = [str(a) for a in argv]
    out[at] = spec
    if config is not None:
        cut = out.index("--") if "--" in out else len(out)
        out[cut:cut] = ["--config", STAGED_CONFIG]
    return out


def _one_shape(args: argparse.Namespace) -> None:
    if args.more_shapes:
        raise ConfigError(
            f"plan arguments: a job plans one SHAPE (put the objects in one "
            f"folder); unrecognized arguments: {' '.join(args.more_shapes)}"
        )


def check_shape_here(args: argparse.Namespace) -> None:
    """ShapeError unless the parsed SHAPE is a built-in name or a local file or folder."""
    from mabgrasp.models.registry import builtin_names

    spec = args.shape
    if spec not in builtin_names() and not Path(spec).expanduser().exists():
        # A job plans a built-in shape or a file it ships from here: anything else
        # would only fail later, on the cluster.
        raise ShapeError(
            f"{spec!r} is neither a file or folder here nor a built-in shape "
            f"({', '.join(builtin_names())})"
        )


def _locate_shape(argv: Sequence[str]) -> tuple[argparse.Namespace, int]:
    """Parse plan arguments and find the index of the SHAPE token among them.

    The token equal to the parsed shape that argparse really reads as SHAPE is
    found by swapping each candidate for a probe, so an option value that happens
    to equal the shape is never mistaken for it.
    """
    parser = _plan_parser()
    args = parser.parse_args(list(argv))
    _one_shape(args)
    for i, tok in enumerate(argv):
        if tok != args.shape:
            continue
        probe = list(argv)
        probe[i] = _PROBE
        with contextlib.suppress(ConfigError):
            if parser.parse_args(probe).shape == _PROBE:
                return args, i
    raise ConfigError(f"cannot locate the shape {args.shape!r} among the plan arguments")


def _job_command(url: str) -> list[str]:
    """How a job starts mabgrasp, without looking it up on PATH.

    A job server on this machine (a loopback address: ``mabgrasp cluster start``)
    runs jobs on this machine, so this interpreter, by its absolute path, runs
    them: a venv whose ``bin/`` is not on PATH works. A remote cluster has its own
    interpreter, reached as ``python`` there (the images in ``docker/`` and
    ``cluster/`` put it on PATH), still without a ``mabgrasp`` script.
    """
    from urllib.parse import urlsplit

    host = (urlsplit(url).hostname or "").lower()
    local = host == "localhost" or host == "::1" or host.startswith("127.")
    if local and sys.executable:
        return [sys.executable, "-m", "mabgrasp"]
    return ["python", "-m", "mabgrasp"]


@contextlib.contextmanager
def _staged(spec: str, config: str | None = None) -> Iterator[tuple[str, str | None, str]]:
    """Yield ``(spec inside the job, working dir or None, display name)``.

    A local file or folder is copied into a temporary directory that lives for
    the duration of the submission (Ray uploads the working dir while
    submitting); so is the ``config`` file, as :data:`STAGED_CONFIG`.
    """
    from mabgrasp.models.registry import builtin_names, check_input, input_files

    path = Path(spec).expanduser()
    local = spec not in builtin_names() and (path.is_file() or path.is_dir())
    if not local and config is None:
        yield spec, None, spec
        return
    with tempfile.TemporaryDirectory(prefix="mabgrasp-job-") as tmp:
        if config is not None:
            shutil.copyfile(Path(config).expanduser(), Path(tmp) / STAGED_CONFIG)
        if not local:
            yield spec, tmp, spec
            return
        if path.is_dir():
            # As `mabgrasp plan DIR` reads it: subfolders too (DatasetError when empty).
            files = input_files(path, recursive=True)
            for f in files:
                check_input(f)  # nothing that is not model input leaves this machine
            name = path.resolve().name or "shapes"
            if not re.fullmatch(r"[\w.-]+", name) or name.startswith("-"):
                name = "shapes"
            dest = Path(tmp) / name
            dest.mkdir()
            for f in files:
                rel = f.relative_to(path)
                (dest / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dest / rel)
        else:
            check_input(path)
            name = path.name
            if name.startswith("-") or name in builtin_names():
                # Neither an option nor a built-in shape to the job's argparse.
                name = "./" + name
            shutil.copy2(path, Path(tmp) / path.name)
        yield name, tmp, path.name
        # The copy is uploaded by now; the temporary directory goes on exit.


# --------------------------------------------------------------------------- jobs
