"""The log protocol between a job and its client: a job's record, the one-line
error it ended with, and the JSON result it printed."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

from mabgrasp.errors import (
    one_line,
)
from mabgrasp.planning.result import PlanResult

#: Ray's default dashboard address, used when no cluster is recorded.
DEFAULT_ADDRESS = "http://127.0.0.1:8265"
TERMINAL_STATUSES = frozenset({"SUCCEEDED", "FAILED", "STOPPED"})
# Metadata key under which a job remembers the shape it was submitted for.
_SHAPE_KEY = "mabgrasp_shape"
# How mabgrasp's command line reports an error (see mabgrasp.cli.main.main).
_CLI_ERROR = "mabgrasp: error: "


# --------------------------------------------------------------------------- requests


@dataclass(frozen=True)
class JobRecord:
    """One submitted job, as :meth:`Client.jobs` lists it.

    Attributes
    ----------
    id : str
        Submission id (``raysubmit_...``).
    status : str
        PENDING, RUNNING, SUCCEEDED, FAILED or STOPPED.
    entrypoint : str
    shape : str
        The shape it was submitted for ("" for jobs not submitted by mabgrasp).
    submitted_at, ended_at : float or None
        Unix times in seconds.
    message : str
        Ray's status message, first line.
    """

    id: str
    status: str
    entrypoint: str
    shape: str
    submitted_at: float | None
    ended_at: float | None
    message: str

    @classmethod
    def _from_ray(cls, d) -> JobRecord:
        def secs(ms):
            return None if not ms else ms / 1000.0

        meta = d.metadata or {}
        status = getattr(d.status, "value", d.status)
        return cls(id=d.submission_id, status=str(status), entrypoint=d.entrypoint or "",
                   shape=meta.get(_SHAPE_KEY, ""), submitted_at=secs(d.start_time),
                   ended_at=secs(d.end_time), message=one_line(d.message or ""))


def _error_line(logs: str, message: str) -> str:
    """The line that says why a job failed: mabgrasp's own error line, else the
    last exception line of a traceback, else Ray's status message."""
    lines = [ln.strip() for ln in logs.splitlines() if ln.strip()]
    for ln in reversed(lines):
        if ln.startswith(_CLI_ERROR):
            return one_line(ln[len(_CLI_ERROR):])
    for ln in reversed(lines):
        if re.match(r"^[A-Za-z_][\w.]*(Error|Exception|Interrupt)\b", ln):
            return one_line(ln)
    first = next((ln for ln in message.splitlines() if ln.strip()), "")
    if first:
        return one_line(first)
    return one_line(lines[-1]) if lines else "no output"


def _result_json(logs: str) -> dict | None:
    """The last JSON object ``mabgrasp plan --json`` printed in ``logs``."""
    for ln in reversed(logs.splitlines()):
        ln = ln.strip()
        if not ln.startswith("{"):
            continue
        try:
            d = json.loads(ln)
        except json.JSONDecodeError:
            continue
        if isinstance(d, dict) and ("best_arm" in d or "results" in d):
            return d
    return None


def _plan_result(d: dict) -> PlanResult:
    d = dict(d)
    shape = d.pop("shape", None)
    if d.get("stop_reason") == "failed":
        from mabgrasp.dataset.tasks import failed_result

        return failed_result(shape or d.get("path", ""), d.get("error_type", ""),
                             d.get("error", ""))
    for key in ("path", "node", "object_s"):  # a dataset item's bookkeeping
        d.pop(key, None)
    result = PlanResult.from_dict(d)
    if shape is not None:
        result.extra.setdefault("shape", shape)
    return result
