"""numba's caches are keyed by each file's own content: every kernel module
carries a salt of the modules it imports (``tools/numba_salt.py``), so a
changed callee recompiles its callers instead of loading them stale."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("numba_salt", ROOT / "tools" / "numba_salt.py")
salt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(salt)


def test_every_kernel_module_carries_the_salt_of_its_imports():
    stale = salt.stale()
    assert not stale, (
        "stale numba cache salts (run `python tools/numba_salt.py --write`): "
        + ", ".join(str(p.relative_to(ROOT)) for p in stale)
    )


def test_a_changed_callee_changes_its_callers_salt_only(tmp_path):
    pkg = tmp_path / "mabgrasp"
    shutil.copytree(ROOT / "mabgrasp", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    before = {p.relative_to(pkg): s for p, s in salt.salts(pkg).items()}
    jaws = pkg / "mesh" / "jaws.py"
    jaws.write_text(jaws.read_text().replace("MIN_STEP = 0.5", "MIN_STEP = 0.25"))
    after = {p.relative_to(pkg): s for p, s in salt.salts(pkg).items()}
    moved = {p for p in before if before[p] != after[p]}
    assert Path("mesh/candidates.py") in moved and Path("mesh/kernel.py") in moved
    assert Path("bandits/thompson_index.py") not in moved, "a module that never imports jaws"
    # Writing the salts settles them: the salt lines themselves do not count.
    for p, s in salt.stale(pkg).items():
        p.write_text(salt._with_salt(p.read_text(), s))
    assert salt.stale(pkg) == {}
