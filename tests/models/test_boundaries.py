"""The layers above the grasp-model contract import no model's modules.

Every ``import`` and ``from ... import`` in the bandits, planning, distributed,
dataset, jobs, experiments and models packages is read with :mod:`ast`,
function-level (lazy) imports included, and none may name a model package.
The registry reaches the models by module path only.
"""

from __future__ import annotations

import ast
from pathlib import Path

import mabgrasp

PACKAGE = Path(mabgrasp.__file__).resolve().parent
ABOVE = ("bandits", "planning", "distributed", "dataset", "jobs", "experiments", "models")
MODELS = ("mabgrasp.planar", "mabgrasp.mesh")

#: Imports still waiting for their move behind the contract: module -> reason.
PENDING: dict[str, str] = {}


def model_imports(path: Path) -> list[str]:
    """The model modules ``path`` imports, anywhere in the file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        found += [n for n in names if n.startswith(MODELS)]
    return sorted(set(found))


def test_model_imports_are_found(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from mabgrasp.planar.shapes import Shape\n"
                   "import mabgrasp.mesh.sdf as s\nfrom mabgrasp import planar\n")
    assert model_imports(src) == ["mabgrasp.mesh.sdf", "mabgrasp.planar",
                                  "mabgrasp.planar.shapes", "mabgrasp.planar.shapes.Shape"]


def test_no_layer_above_the_contract_imports_a_model():
    offenders = {}
    for layer in ABOVE:
        for path in sorted((PACKAGE / layer).rglob("*.py")):
            rel = path.relative_to(PACKAGE).as_posix()
            found = model_imports(path)
            if found and rel not in PENDING:
                offenders[rel] = found
    assert offenders == {}


def test_pending_list_is_not_stale():
    # An entry whose import is gone must leave the list, so it only shrinks.
    for rel in PENDING:
        assert model_imports(PACKAGE / rel), f"{rel} imports no model any more: drop it"
