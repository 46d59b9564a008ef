"""A result store that loses nothing: one JSON line per planned object.

``mabgrasp plan DIR --out results.jsonl`` appends a line as soon as an object is
done (see :class:`ResultStore`). Each line is self-contained: the shape path,
the sha256 of its file, the full plan config and its hash, the result (or the
error type and message), the wall time and the worker node.

Durability: a line is written with one ``write`` of the whole encoded line to a
file opened with ``O_APPEND``, then flushed and ``fsync``-ed before the next
object is reported done, so a crash (even ``kill -9``) can at worst leave the
*last* line torn. Opening the store detects a torn last line (no trailing
newline, or not valid JSON) and cuts it off; that object is simply planned
again. An exclusive ``flock`` keeps two runs from appending to one file.

Resume: an object is done when a line with its path, the same file sha256, the
same config hash and the results tag of the model that plans it (its kind and
``RESULTS_VERSION``, :func:`~mabgrasp.models.registry.results_tag`) exists
(an error line counts: a corrupt file stays corrupt until its bytes change).
A rerun skips those and never writes a second line for them, so after a crash
or Ctrl-C only the objects that were in flight are planned again. A rerun
asked to retry the stored failures (``mabgrasp plan --retry-failed``) plans
those again and appends their new line; the last line of an object is its current one.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mabgrasp.dataset.tasks import ObjectOutcome, failed_result
from mabgrasp.errors import ConfigError, MabgraspError
from mabgrasp.models.registry import results_tag

__all__ = ["ResultStore", "StoreSummary", "read_records", "summarize", "record_result",
           "StoreError"]

#: Format version written in every line.
FORMAT = 1


class StoreError(MabgraspError):
    """A result file cannot be opened, locked or read."""


def _key(path: str, sha256: str, config_hash: str, model: str | None = None) -> bytes:
    # A 16-byte digest rather than the strings: 100,000 done objects then take
    # a few MB of the driver, not tens. ``model`` is the results tag a line
    # was made under (the current one of the path's model when asking).
    if model is None:
        model = results_tag(path)
    text = "\0".join((path, sha256, config_hash, model)).encode()
    return hashlib.blake2b(text, digest_size=16).digest()


def record_of(outcome: ObjectOutcome) -> dict:
    """The JSON record (one line) of an outcome."""
    t = outcome.task
    return {
        "format": FORMAT, "path": t.path, "sha256": t.sha256, "config": t.config.to_dict(),
        "config_hash": t.config.hash(), "model_results": results_tag(t.path),
        "status": "ok" if outcome.ok else "error",
        "result": outcome.result, "error_type": outcome.error_type, "error": outcome.error,
        "wall_s": outcome.wall_s, "node": outcome.node, "host": outcome.host,
        "pid": outcome.pid,
        "finished_at": time.time(),
    }


def _parse_lines(data: bytes) -> tuple[list[dict], int, list[int]]:
    """Records of the complete lines of ``data``, bytes that end the last good line,
    and the (1-based) numbers of the unreadable complete lines."""
    records = []
    bad: list[int] = []
    good_end = 0
    pos = 0
    number = 0
    while True:
        nl = data.find(b"\n", pos)
        if nl < 0:
            break
        line = data[pos:nl].strip()
        number += 1
        if line:
            try:
                rec = json.loads(line)
                if not isinstance(rec, dict) or "path" not in rec:
                    raise ValueError("not a record")
                records.append(rec)
                good_end = nl + 1
            except ValueError:  # UnicodeDecodeError included
                bad.append(number)
        else:
            good_end = nl + 1
        pos = nl + 1
    return records, good_end, bad


def read_records(path: str | os.PathLike[str]) -> Iterator[dict]:
    """Every readable record of a result file, in file order (a torn last line and
    unreadable lines are skipped).

    Raises
    ------
    StoreError
        The file cannot be read.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise StoreError(f"cannot read {path}: {exc.strerror or exc}") from None
    records, _, _ = _parse_lines(data)
    yield from records


class ResultStore:
    """Append-only JSONL result file with resume (see the module docstring).

    Parameters
    ----------
    path : path-like
        The ``--out`` file; created (with its folder) when missing.

    Attributes
    ----------
    repaired_bytes : int
        Bytes of a torn last line cut off on opening.
    unreadable_lines : int
        Complete lines that were not records (left in place, ignored).

    Raises
    ------
    StoreError
        The file cannot be opened, or another run holds it.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ConfigError(f"--out must be a file, {self.path} is a folder")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        except OSError as exc:
            raise StoreError(f"cannot open {self.path}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self._fd)
            raise StoreError(f"{self.path} is in use by another run") from None
        self._done: set[bytes] = set()
        self._failed: set[bytes] = set()
        self.repaired_bytes = 0
        self.unreadable_lines = 0
        self._load()

    def _load(self) -> None:
        size = os.fstat(self._fd).st_size
        data = os.pread(self._fd, size, 0) if size else b""
        records, good_end, bad = _parse_lines(data)
        # Whatever follows the last complete good line is a write a crash cut short.
        tail = data[good_end:]
        if tail and b"\n" not in tail:
            os.ftruncate(self._fd, good_end)
            os.fsync(self._fd)
            self.repaired_bytes = len(tail)
        self.unreadable_lines = len(bad)
        for rec in records:
            # A line without a model's results tag predates them: never reused.
            key = _key(rec.get("path", ""), rec.get("sha256", ""), rec.get("config_hash", ""),
                       str(rec.get("model_results", "")))
            self._done.add(key)
            # The last line of a key decides: a retried failure that worked is done.
            (self._failed.add if rec.get("result") is None else self._failed.discard)(key)

    def __len__(self) -> int:
        return len(self._done)

    def is_done(self, path: str, sha256: str, config_hash: str) -> bool:
        """A line for this object, file content and config exists."""
        return _key(path, sha256, config_hash) in self._done

    def is_failed(self, path: str, sha256: str, config_hash: str) -> bool:
        """The current line for this object, file content and config is a failure."""
        return _key(path, sha256, config_hash) in self._failed

    @property
    def failures(self) -> int:
        """Objects (path, file content, config) whose current line is a failure."""
        return len(self._failed)

    def append(self, outcome: ObjectOutcome) -> bool:
        """Write the outcome's line (durably) unless the object is already done (a
        stored failure is not: its retry's line is appended).

        Returns
        -------
        bool
            False when a line for the object was already there (nothing written).
        """
        t = outcome.task
        key = _key(t.path, t.sha256, t.config.hash())
        if key in self._done and key not in self._failed:
            return False
        line = (json.dumps(record_of(outcome), separators=(",", ":")) + "\n").encode()
        view = memoryview(line)
        while view:
            # One write for the whole line on a regular file; a short write (a full
            # disk) continues, and a crash in between leaves a torn line the next
            # open cuts off.
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)
        self._done.add(key)
        (self._failed.discard if outcome.ok else self._failed.add)(key)
        return True

    def close(self) -> None:
        if self._fd >= 0:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def record_result(rec: dict):
    """The :class:`~mabgrasp.planning.result.PlanResult` of a record (a failed one marked as
    :func:`~mabgrasp.dataset.tasks.failed_result` does), with the path in ``extra["shape"]``."""
    from mabgrasp.planning.result import PlanResult

    cfg = rec.get("config") or {}
    if rec.get("result") is None:
        return failed_result(rec["path"], rec.get("error_type", ""), rec.get("error", ""),
                             policy=cfg.get("policy", ""), seed=cfg.get("seed", 0))
    result = PlanResult.from_dict(rec["result"])
    result.extra.setdefault("shape", rec["path"])
    return result


@dataclass(frozen=True)
class StoreSummary:
    """Counts, the P_F distribution and the failures of a result file.

    Every count is over the objects' current lines: the last line of each path
    (a re-planned object, after its file changed or a retried failure, has
    older lines, counted in ``superseded`` only).

    Attributes
    ----------
    planned, failed : int
        Objects whose current line is a plan / a failure.
    configs : int
        Distinct config hashes among the current lines.
    p_f : tuple of float
        (min, 10%, 25%, 50%, 75%, 90%, max) of the chosen grasps' P_F (empty
        when nothing was planned).
    p_f_mean : float
    failures : tuple of (path, error_type, error)
    wall_s : float
        Sum of the objects' wall times (current lines).
    nodes : int
        Distinct machines that planned (the host name a line records; a line
        of an older mabgrasp without one counts its Ray node).
    histogram : tuple of (float, int)
        Chosen grasps per P_F bin of width 0.1: (bin start, count).
    superseded : int
        Older lines of re-planned objects.
    unreadable : tuple of int
        Numbers (1-based) of complete lines that are not records, skipped.
    torn_tail : bool
        The file ends in an incomplete line (a write a crash cut short; the
        next run cuts it off and plans that object again).
    """

    planned: int
    failed: int
    configs: int
    p_f: tuple
    p_f_mean: float
    failures: tuple
    wall_s: float
    nodes: int
    histogram: tuple = ()
    superseded: int = 0
    unreadable: tuple = ()
    torn_tail: bool = False

    def lines(self) -> list[str]:
        out = [f"{self.planned} planned, {self.failed} failed"
               f" ({self.configs} config{'s' if self.configs != 1 else ''},"
               f" {self.nodes} node{'s' if self.nodes != 1 else ''},"
               f" {self.wall_s:.1f} s of object time)"]
        if self.superseded:
            out.append(f"{self.superseded} older line{'s' if self.superseded != 1 else ''} of "
                       "re-planned objects not counted")
        if self.unreadable:
            shown = ", ".join(str(n) for n in self.unreadable[:10])
            more = ", ..." if len(self.unreadable) > 10 else ""
            out.append(f"unreadable: {len(self.unreadable)} line"
                       f"{'s' if len(self.unreadable) != 1 else ''} not records, skipped "
                       f"(line {shown}{more})")
        if self.torn_tail:
            out.append("torn last line (an interrupted write): the next run plans that "
                       "object again")
        if self.p_f:
            q = self.p_f
            out.append(f"P_F of the chosen grasps: mean {self.p_f_mean:.3f}  min {q[0]:.3f}  "
                       f"10% {q[1]:.3f}  25% {q[2]:.3f}  median {q[3]:.3f}  75% {q[4]:.3f}  "
                       f"90% {q[5]:.3f}  max {q[6]:.3f}")
            out.append("histogram: " + "  ".join(f"{lo:.1f}-{lo + 0.1:.1f}: {n}"
                                                 for lo, n in self.histogram))
        for path, etype, msg in self.failures:
            out.append(f"failed: {path}: {etype}: {msg}")
        return out


def summarize(path: str | os.PathLike[str]) -> StoreSummary:
    """:class:`StoreSummary` of a result file.

    Raises
    ------
    StoreError
        The file cannot be read, or is not a result store (it is not empty and
        none of its lines is a record).
    """
    import numpy as np

    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise StoreError(f"cannot read {path}: {exc.strerror or exc}") from None
    records, good_end, bad = _parse_lines(data)
    if not records and data.strip():
        raise StoreError(f"{path} is not a result store: no line of it is a record of "
                         "`mabgrasp plan --out`")
    tail = data[good_end:]
    torn = bool(tail.strip()) and b"\n" not in tail
    current: dict[str, dict] = {}
    for rec in records:
        current.pop(str(rec["path"]), None)  # re-inserted: input order of the last lines
        current[str(rec["path"])] = rec
    pf, failures, configs, nodes = [], [], set(), set()
    wall = 0.0
    for rec in current.values():
        configs.add(rec.get("config_hash", ""))
        nodes.add(rec.get("host") or rec.get("node", ""))
        wall += float(rec.get("wall_s") or 0.0)
        res = rec.get("result")
        if res is None:
            failures.append((rec["path"], rec.get("error_type", ""), rec.get("error", "")))
        else:
            pf.append(float(res["p_f"]))
    a = np.asarray(pf, dtype=np.float64)
    q = tuple(float(v) for v in np.quantile(a, [0, 0.1, 0.25, 0.5, 0.75, 0.9, 1])) if a.size \
        else ()
    counts = np.histogram(a, bins=10, range=(0.0, 1.0))[0] if a.size else np.zeros(0, int)
    bins = tuple((i / 10, int(n)) for i, n in enumerate(counts))
    return StoreSummary(planned=int(a.size), failed=len(failures), configs=len(configs),
                        p_f=q, p_f_mean=float(a.mean()) if a.size else math.nan,
                        failures=tuple(failures), wall_s=wall, nodes=len(nodes),
                        histogram=bins, superseded=len(records) - len(current),
                        unreadable=tuple(bad), torn_tail=torn)
