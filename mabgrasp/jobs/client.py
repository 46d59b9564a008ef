"""Plans as Ray jobs: submit ``mabgrasp plan`` to a cluster, follow it, read its result.

A job runs ``mabgrasp plan SHAPE ... --json`` on the cluster. A shape given as a
local file (an image or a mesh) travels with the job: it is copied into a fresh
directory that becomes the job's ``runtime_env`` working dir. A folder of shapes
goes as one job with one result per shape. A built-in shape name (``mabgrasp
shapes``) needs no file, and anything that is neither is passed as is, so it
must name a file on the cluster.

The result is read back from the JSON line the job prints and turned into the
same :class:`~mabgrasp.planning.planner.PlanResult` a local :func:`mabgrasp.plan` returns.

Authentication: the token is, in this order, the ``token`` argument, the token of
the cluster recorded in the state file when ``address`` is that cluster (see
:mod:`mabgrasp.jobs.cluster`), or whatever Ray itself finds (``RAY_AUTH_TOKEN``,
``RAY_AUTH_TOKEN_PATH``, ``~/.ray/auth_token``). As in every Ray job client,
``RAY_API_SERVER_ADDRESS`` or ``RAY_ADDRESS`` in the environment override
``address``.
"""

from __future__ import annotations

import contextlib
import os
import shlex
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from mabgrasp.errors import (
    AuthError,
    ClusterError,
    ConfigError,
    JobError,
    MabgraspError,
    check_real,
    one_line,
)
from mabgrasp.jobs.job import Job
from mabgrasp.jobs.logs import (
    _SHAPE_KEY,
    DEFAULT_ADDRESS,
    TERMINAL_STATUSES,
    JobRecord,
)
from mabgrasp.jobs.request import (
    PlanRequest,
    _job_command,
    _locate_shape,
    _staged,
    check_job_args,
    check_shape_here,
    parse_plan_argv,
    plan_scheme,
    staged_argv,
)

__all__ = [
    "DEFAULT_ADDRESS",
    "TERMINAL_STATUSES",
    "Client",
    "Job",
    "JobRecord",
    "PlanRequest",
    "parse_plan_argv",
]


def _normalize(address: str) -> str:
    a = address.strip().rstrip("/")
    if not a:
        raise ConfigError("address must not be empty")
    return a if "://" in a else f"http://{a}"


class Client:
    """Submit plans to a Ray cluster's job server and read their results.

    Parameters
    ----------
    address : str, optional
        Dashboard URL ``http://host:port``. Default: the cluster recorded in
        ``state_file``, else ``http://127.0.0.1:8265``. The recorded cluster's GCS
        address is accepted too.
    token : str, optional
        Authentication token; see the module docstring for the default.
    state_file : path-like, optional
        Cluster state file (default :func:`mabgrasp.jobs.cluster.default_state_file`).
    timeout : float
        Seconds for the initial connection check.

    Raises
    ------
    ClusterError
        Nothing answers at the address, or it is not a Ray job server.
    AuthError
        The cluster rejected the token, or none was found.

    Examples
    --------
    >>> from mabgrasp.jobs import Client          # doctest: +SKIP
    >>> job = Client().submit("fish", grasps=200, max_pulls=2000, seed=0)
    >>> job.result(timeout=300).best_arm
    """

    def __init__(
        self,
        address: str | None = None,
        *,
        token: str | None = None,
        state_file: str | os.PathLike[str] | None = None,
        timeout: float = 10.0,
    ):
        from mabgrasp.jobs.cluster import load_cluster

        timeout = check_real("timeout", timeout, 0.0, low_open=True)
        if token is not None and (not isinstance(token, str) or not token.strip()):
            raise ConfigError("token must be a non-empty string")
        try:
            recorded = load_cluster(state_file)
        except ClusterError:
            if address is None:
                raise
            recorded = None  # an explicit address does not need the record
        if address is None:
            url = recorded.dashboard_url if recorded is not None else DEFAULT_ADDRESS
        else:
            url = _normalize(address)
            if recorded is not None and url == f"http://{recorded.address}":
                url = recorded.dashboard_url
        if token is None and recorded is not None and url == recorded.dashboard_url:
            token = recorded.token()
        self._address = url
        self._timeout = float(timeout)
        self._headers = {"Authorization": f"Bearer {token.strip()}"} if token else None
        self._sdk = self._connect()

    @property
    def address(self) -> str:
        """The job server's URL."""
        return self._address

    @property
    def sdk(self) -> Any:
        """Ray's ``JobSubmissionClient`` for this server (call it inside
        :meth:`sdk_errors`)."""
        return self._sdk

    def __repr__(self) -> str:
        return f"Client({self._address!r})"

    def _connect(self):
        import requests

        # Ray's job client sends its requests without a timeout; check first that
        # something answers, so an unreachable address fails fast.
        try:
            requests.get(f"{self._address}/api/version", timeout=self._timeout)
        except requests.RequestException as exc:
            raise ClusterError(
                f"cannot reach a Ray job server at {self._address} ({type(exc).__name__}); "
                "is the cluster running? (mabgrasp cluster status)"
            ) from None
        from ray.job_submission import JobSubmissionClient

        with self.sdk_errors():
            return JobSubmissionClient(self._address, headers=self._headers)

    @contextlib.contextmanager
    def sdk_errors(self, job_id: str | None = None) -> Iterator[None]:
        """Turn Ray SDK exceptions into mabgrasp's one-line errors."""
        import requests
        from ray.exceptions import AuthenticationError

        try:
            yield
        except MabgraspError:
            raise
        except AuthenticationError as exc:
            if "invalid" in str(exc).lower() or "forbidden" in str(exc).lower():
                msg = f"the cluster at {self._address} rejected the authentication token"
            else:
                msg = (
                    f"the cluster at {self._address} needs an authentication token and none "
                    "was found: give --state-file the state file `mabgrasp cluster start` "
                    "wrote, or set RAY_AUTH_TOKEN_PATH to the cluster's token file; or it "
                    "has token auth disabled and this client sent one"
                )
            raise AuthError(msg) from None
        except (ConnectionError, requests.RequestException) as exc:
            raise ClusterError(
                f"lost the connection to {self._address} ({type(exc).__name__})"
            ) from None
        except RuntimeError as exc:
            text = str(exc)
            if job_id is not None and ("404" in text or "does not exist" in text):
                raise JobError(f"no job {job_id!r} on the cluster at {self._address}") from None
            if job_id is None and "404" in text:
                raise ClusterError(f"{self._address} is not a Ray job server") from None
            raise JobError(one_line(text)) from None

    # -- submitting

    def submit(
        self,
        shape: str | os.PathLike[str],
        policy: str = "thompson",
        *,
        grasps: int = 1000,
        max_pulls: int = 10_000,
        epsilon: float | None = None,
        seed: int = 0,
        policy_params: Mapping | None = None,
        extra_args: Sequence[str] = (),
        wait: bool = False,
        timeout: float | None = None,
        num_cpus: float | None = None,
    ) -> Job:
        """Submit one plan as a Ray job.

        Parameters
        ----------
        shape : str or path-like
            Built-in shape name, image or mesh file, or a folder of them (shipped
            with the job), or a path that exists on the cluster. A mesh's result
            has its 3D grasp in ``grasp`` (pose, quaternion, contacts, normals).
        policy, grasps, max_pulls, epsilon, seed
            As ``mabgrasp plan`` (``--policy``, ``--grasps``, ``--max-pulls``,
            ``--epsilon``, ``--seed``).
        policy_params : mapping, optional
            The policy's own parameters (``--policy-param KEY=VALUE``), checked
            against its constructor before anything is submitted.
        extra_args : sequence of str
            More ``mabgrasp plan`` options, e.g. ``["--grid", "50"]``.
        wait : bool
            Return only once the job has ended (read the outcome with
            :meth:`Job.result`).
        timeout : float, optional
            With ``wait``: seconds before :class:`JobError`.
        num_cpus : float, optional
            CPUs the job reserves on the cluster; jobs beyond the free CPUs queue
            as PENDING. Default 1; 0 for a folder (its objects are Ray tasks) and
            for a Ray scheme (``--parallel``, ``[execution]``): they reserve their own.

        Returns
        -------
        Job
        """
        req = PlanRequest(
            shape=os.fspath(shape),
            policy=policy,
            grasps=grasps,
            max_pulls=max_pulls,
            epsilon=epsilon,
            seed=seed,
            policy_params=policy_params or {},
            extra_args=tuple(extra_args),
        )
        return self.submit_argv(req.argv(), wait=wait, timeout=timeout, num_cpus=num_cpus)

    def submit_argv(
        self,
        argv: Sequence[str],
        *,
        wait: bool = False,
        timeout: float | None = None,
        num_cpus: float | None = None,
    ) -> Job:
        """Submit ``mabgrasp plan ARGV... --json`` as a Ray job.

        ``argv`` are ``mabgrasp plan``'s arguments (SHAPE and options), checked
        here with :func:`parse_plan_argv`; a local SHAPE file or folder is shipped
        with the job. See :meth:`submit` for the rest.

        Raises
        ------
        ConfigError
            Bad plan arguments or ``num_cpus``.
        DatasetError
            SHAPE is a local folder without images.
        """
        argv = [str(a) for a in argv]
        args, at = _locate_shape(argv)
        check_shape_here(args)
        folder = Path(args.shape).expanduser().is_dir()
        if num_cpus is not None:
            num_cpus = check_real("num_cpus", num_cpus, 0.0)
        check_job_args(args)
        if num_cpus is None:
            num_cpus = 0.0 if folder or plan_scheme(args) != "serial" else 1.0
        with _staged(args.shape, args.config) as (spec, working_dir, name):
            job_argv = staged_argv(argv, at, spec, args.config)
            # In front: after a "--" among the user's arguments they would be positional.
            front = [*_job_command(self._address), "plan", "--json", "--no-progress"]
            if folder and args.address is None:
                # The folder's objects run as tasks of the job's own cluster.
                front += ["--address", "auto"]
            entrypoint = shlex.join([*front, *job_argv])
            kwargs = {}
            if working_dir is not None:
                kwargs["runtime_env"] = {"working_dir": working_dir}
            with self.sdk_errors():
                job_id = self._sdk.submit_job(
                    entrypoint=entrypoint,
                    entrypoint_num_cpus=num_cpus,
                    metadata={_SHAPE_KEY: name},
                    **kwargs,
                )
        job = Job(self, job_id)
        if wait:
            job.wait(timeout)
        return job

    # -- finding jobs

    def job(self, job_id: str) -> Job:
        """The job with this submission id.

        Raises
        ------
        JobError
            No such job on the cluster.
        """
        if not isinstance(job_id, str) or not job_id.strip():
            raise ConfigError(f"job id must be a non-empty string, got {job_id!r}")
        job = Job(self, job_id.strip())
        job.status()
        return job

    def jobs(self) -> list[JobRecord]:
        """All submitted jobs the cluster knows of, oldest first."""
        with self.sdk_errors():
            details = self._sdk.list_jobs()
        records = [JobRecord._from_ray(d) for d in details if d.submission_id]
        return sorted(records, key=lambda r: (r.submitted_at or 0.0, r.id))
