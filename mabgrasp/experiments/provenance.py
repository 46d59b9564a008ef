"""Where each committed output came from: its results version and configuration hash.

Every run of :func:`~mabgrasp.experiments.paper.run_experiments` records, in
``<out>/provenance.json``, each output file it wrote (the figures, CSVs, the
report) with :data:`mabgrasp.version.RESULTS_VERSION` and the hash of the
study's configuration key (:meth:`~mabgrasp.experiments.study.StudyConfig.key`).
Files it did not write keep their earlier entries, so a partial run never
passes off old files as new. ``tests/test_committed_outputs.py`` fails when a
committed output is of another results version.
"""

from __future__ import annotations

import json
from pathlib import Path

from mabgrasp.experiments.output import atomic_write_text
from mabgrasp.models.registry import kind_results_tag
from mabgrasp.version import RESULTS_VERSION, key_digest

__all__ = ["PROVENANCE", "output_snapshot", "outputs", "read_provenance", "stale_outputs",
           "stamp_outputs"]

#: The provenance file of an output folder.
PROVENANCE = "provenance.json"


def outputs(out_dir: str | Path) -> list[str]:
    """The output files of a folder (its caches, hidden, and the provenance file left out)."""
    return sorted(p.name for p in Path(out_dir).iterdir()
                  if p.is_file() and not p.name.startswith(".") and p.name != PROVENANCE
                  and not p.name.endswith(".tmp"))


def read_provenance(out_dir: str | Path) -> dict:
    """``{file: {"results_version", "config_hash", ...}}`` (empty when there is none)."""
    path = Path(out_dir) / PROVENANCE
    if not path.exists():
        return {}
    return json.loads(path.read_text())["files"]


def output_snapshot(out_dir: str | Path) -> dict[str, tuple[int, int]]:
    """``{name: (mtime_ns, size)}`` of the outputs in ``out_dir`` now, so a run can
    tell afterwards which files it wrote (file times come from a coarse kernel
    clock, which may lag ``time.time()``: comparing with a start time misses
    files written within its first tick)."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return {}
    snap = {}
    for name in outputs(out_dir):
        st = (out_dir / name).stat()
        snap[name] = (st.st_mtime_ns, st.st_size)
    return snap


def stamp_outputs(out_dir: str | Path, study_key: str,
                  before: dict[str, tuple[int, int]], model: str | None = None) -> Path:
    """Record every output that is new or changed since the snapshot ``before``
    (:func:`output_snapshot`) as made under this results version and
    ``study_key``'s hash, and, given a model kind (``"mesh"``), under that
    model's results tag (:func:`~mabgrasp.models.registry.kind_results_tag`).

    Returns
    -------
    Path of ``provenance.json``.
    """
    out_dir = Path(out_dir)
    files = read_provenance(out_dir)
    entry = {"results_version": RESULTS_VERSION, "config_hash": key_digest(study_key, 16)}
    if model is not None:
        entry["model_results"] = kind_results_tag(model)
    for name, now in output_snapshot(out_dir).items():
        if before.get(name) != now:
            files[name] = dict(entry)
    text = json.dumps({"results_version": RESULTS_VERSION, "files": files}, indent=1,
                      sort_keys=True)
    return atomic_write_text(out_dir / PROVENANCE, text + "\n")


def stale_outputs(out_dir: str | Path) -> list[str]:
    """Output files of ``out_dir`` not recorded under the current results version
    (and, where the entry names a model's results tag, under that model's current
    one)."""
    files = read_provenance(out_dir)

    def current(entry: dict) -> bool:
        if entry.get("results_version") != RESULTS_VERSION:
            return False
        tag = entry.get("model_results")
        return tag is None or tag == kind_results_tag(str(tag).rsplit("-", 1)[0])

    return [n for n in outputs(out_dir) if not current(files.get(n, {}))]
