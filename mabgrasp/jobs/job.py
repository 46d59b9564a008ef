"""One submitted plan: its status, logs and result (:class:`Job`).

A :class:`Job` is what :meth:`mabgrasp.jobs.client.Client.submit` returns: a
handle on a Ray job running ``mabgrasp plan ... --json``, which follows its
logs, waits for it and reads its result back into the same
:class:`~mabgrasp.planning.result.PlanResult` a local plan gives.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from contextlib import AbstractContextManager
from typing import Any, Protocol

from mabgrasp.errors import ClusterError, JobError, check_real, one_line
from mabgrasp.jobs.logs import (
    TERMINAL_STATUSES,
    JobRecord,
    _error_line,
    _plan_result,
    _result_json,
)
from mabgrasp.planning.result import PlanResult

__all__ = ["Job", "JobClient"]


class JobClient(Protocol):
    """What a :class:`Job` needs of the client that made it
    (:class:`mabgrasp.jobs.client.Client`): its address, Ray's job SDK and the
    context that turns the SDK's errors into mabgrasp's."""

    @property
    def address(self) -> str: ...

    @property
    def sdk(self) -> Any: ...

    def sdk_errors(self, job_id: str | None = None) -> AbstractContextManager[None]: ...


class Job:
    """A plan job on a cluster. Get one from :meth:`Client.submit` or :meth:`Client.job`.

    Parameters
    ----------
    client : JobClient
    job_id : str
        Submission id.
    """

    def __init__(self, client: JobClient, job_id: str):
        self._client = client
        self._id = job_id

    def __repr__(self) -> str:
        return f"Job({self._id!r}, address={self._client.address!r})"

    @property
    def id(self) -> str:
        """Submission id (``raysubmit_...``)."""
        return self._id

    def info(self) -> JobRecord:
        """Status, entrypoint, times and Ray's message."""
        with self._client.sdk_errors(self._id):
            return JobRecord._from_ray(self._client.sdk.get_job_info(self._id))

    def status(self) -> str:
        """PENDING, RUNNING, SUCCEEDED, FAILED or STOPPED.

        Raises
        ------
        JobError
            No such job on the cluster.
        """
        with self._client.sdk_errors(self._id):
            s = self._client.sdk.get_job_status(self._id)
        return str(getattr(s, "value", s))

    def logs(self) -> str:
        """Everything the job printed so far."""
        with self._client.sdk_errors(self._id):
            return self._client.sdk.get_job_logs(self._id)

    def follow_logs(self) -> Iterator[str]:
        """Yield the job's output as it comes, until the job ends."""
        import asyncio

        import aiohttp

        self.status()  # a clear JobError for an unknown id, before the websocket
        stream = self._client.sdk.tail_job_logs(self._id)
        loop = asyncio.new_event_loop()
        try:
            while True:
                try:
                    with self._client.sdk_errors(self._id):
                        chunk = loop.run_until_complete(stream.__anext__())
                except StopAsyncIteration:
                    return
                except aiohttp.ClientError as exc:
                    raise ClusterError(
                        f"lost the log stream of job {self._id}: {one_line(exc)}"
                    ) from None
                yield chunk
        finally:
            with contextlib.suppress(Exception):
                loop.run_until_complete(stream.aclose())
            loop.close()

    def wait(self, timeout: float | None = None) -> str:
        """Block until the job has ended; return its final status.

        Parameters
        ----------
        timeout : float, optional
            Seconds; wait for ever when omitted.

        Raises
        ------
        JobError
            Still not ended after ``timeout`` seconds, or unknown job.
        """
        if timeout is not None:
            timeout = check_real("timeout", timeout, 0.0)
        deadline = None if timeout is None else time.monotonic() + timeout
        pause = 0.2
        while True:
            status = self.status()
            if status in TERMINAL_STATUSES:
                return status
            if deadline is not None and time.monotonic() >= deadline:
                raise JobError(f"job {self._id} is still {status} after {timeout:g} s")
            time.sleep(
                pause if deadline is None else max(0.0, min(pause, deadline - time.monotonic()))
            )
            pause = min(1.0, pause * 1.5)

    def cancel(self) -> bool:
        """Ask the cluster to stop the job. False if it had already ended."""
        with self._client.sdk_errors(self._id):
            return bool(self._client.sdk.stop_job(self._id))

    def error(self) -> str:
        """Why the job failed: the last error line of its logs (or Ray's message)."""
        return _error_line(self.logs(), self.info().message)

    def result_json(self, timeout: float | None = None) -> dict:
        """Wait for the job and return the JSON object ``mabgrasp plan --json`` printed.

        Raises
        ------
        JobError
            The job failed (the message has the last error line of its logs), was
            stopped, did not end within ``timeout``, or printed no plan JSON.
        """
        status = self.wait(timeout)
        if status == "FAILED":
            # A folder whose objects partly failed exits 1 with every result printed.
            logs = self.logs()
            d = _result_json(logs)
            if d is not None and "results" in d:
                return d
            raise JobError(f"job {self._id} failed: {_error_line(logs, self.info().message)}")
        if status == "STOPPED":
            raise JobError(f"job {self._id} was stopped before it finished")
        d = _result_json(self.logs())
        if d is None:
            raise JobError(f"job {self._id} succeeded but its logs hold no plan JSON")
        return d

    def result(self, timeout: float | None = None) -> PlanResult | list[PlanResult]:
        """Wait for the job and return its plan, as a local :func:`mabgrasp.plan` does.

        Returns
        -------
        PlanResult, or list of PlanResult for a folder (in the job's file order,
        each with its file name in ``extra["shape"]``; an object that failed is
        marked by :func:`mabgrasp.dataset.tasks.failed_result`: ``best_arm`` -1,
        ``stop_reason`` "failed", the error in ``extra``).

        Raises
        ------
        JobError
            As :meth:`result_json`, or the JSON is not a plan result.
        """
        d = self.result_json(timeout)
        try:
            if "results" in d:
                return [_plan_result(item) for item in d["results"]]
            d = dict(d)
            d.pop("shape", None)
            return PlanResult.from_dict(d)
        except (TypeError, ValueError, KeyError) as exc:
            raise JobError(
                f"job {self._id} printed an unreadable result: {one_line(exc)}"
            ) from None
