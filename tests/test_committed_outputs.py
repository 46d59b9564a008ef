"""The committed outputs (experiments/out/<protocol>/) record the results version
and configuration hash they came from (issue 26, item 3).

Cheap: reads ``provenance.json`` only. When ``RESULTS_VERSION`` moves, the
version test fails until the outputs are regenerated from empty caches
(``python experiments/reproduce.py``).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mabgrasp.experiments.provenance import outputs, read_provenance, stale_outputs
from mabgrasp.experiments.setups import PROTOCOLS

OUT = Path(__file__).resolve().parents[1] / "experiments" / "out"


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_every_committed_output_has_a_provenance_entry(protocol):
    d = OUT / protocol
    files = read_provenance(d)
    assert files, f"{d} has no provenance.json"
    assert set(files) == set(outputs(d)), "outputs without an entry, or entries without a file"
    for name, entry in files.items():
        assert isinstance(entry["results_version"], int), name
        assert entry["config_hash"] is None or len(entry["config_hash"]) == 16, name


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_committed_outputs_are_of_the_current_results_version(protocol):
    stale = stale_outputs(OUT / protocol)
    assert not stale, f"{protocol}: outputs of another results version: {', '.join(stale)}"


@pytest.mark.parametrize("folder", ["mesh", "physics"])
def test_model_outputs_name_their_model_and_are_current(folder):
    """The mesh and physics outputs come from one model each: every file has an
    entry with that model's results tag, and the tag is the model's current one
    (a change of the mesh model's results makes them stale until rerun)."""
    d = OUT / folder
    files = read_provenance(d)
    assert set(files) == set(outputs(d)), "outputs without an entry, or entries without a file"
    assert all(str(e.get("model_results", "")).split("-")[0] in ("planar", "mesh")
               for e in files.values()), "an output without its model's results tag"
    stale = stale_outputs(d)
    assert not stale, f"{folder}: outputs of another results version: {', '.join(stale)}"


def test_a_model_s_results_tag_makes_its_outputs_stale(tmp_path, monkeypatch):
    import mabgrasp.mesh.inputs as mesh_inputs
    from mabgrasp.experiments.provenance import output_snapshot, stamp_outputs

    before = output_snapshot(tmp_path)
    (tmp_path / "mesh.json").write_text("{}")
    stamp_outputs(tmp_path, "key", before, model="mesh")
    assert stale_outputs(tmp_path) == []
    monkeypatch.setattr(mesh_inputs, "RESULTS_VERSION", mesh_inputs.RESULTS_VERSION + 1)
    assert stale_outputs(tmp_path) == ["mesh.json"]


def test_a_run_stamps_what_it_wrote_and_only_that(tmp_path):

    from mabgrasp.experiments.provenance import output_snapshot, stamp_outputs
    from mabgrasp.version import RESULTS_VERSION

    (tmp_path / "old.csv").write_text("a\n")
    (tmp_path / ".study.pkl").write_bytes(b"")
    before = output_snapshot(tmp_path)
    (tmp_path / "new.csv").write_text("b\n")
    stamp_outputs(tmp_path, "key", before)
    files = read_provenance(tmp_path)
    assert set(files) == {"new.csv"}
    assert files["new.csv"]["results_version"] == RESULTS_VERSION
    assert stale_outputs(tmp_path) == ["old.csv"]
