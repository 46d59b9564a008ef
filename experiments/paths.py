"""Where the experiment scripts find the paper's shapes and write their output
(imported by the scripts beside it; experiments/ is not a package)."""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The paper's shapes (Kimia-99), beside the project: ``../shared/data/kimia99``.
KIMIA99 = HERE.parents[1] / "shared" / "data" / "kimia99"
#: The scripts' output directory.
OUT = HERE / "out"
OCRTOC = HERE.parents[1] / "shared" / "data" / "meshes" / "ocrtoc"
