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


def source_numba_cache() -> Path:
    """Point numba's cache at a folder named by a digest of every ``mabgrasp``
    source file, and return it (call before numba is imported).

    numba keys a cached function by its own file's time stamp only, so a
    kernel whose callee in another file changed keeps running the old callee
    from the cache (a candidate sampler compiled before a change of
    ``mesh/jaws.py`` still checked the old hand). A script that writes
    committed results compiles against exactly the code it is run with; the
    spawned workers inherit the setting.
    """
    import hashlib
    import os
    import tempfile

    h = hashlib.sha256()
    src = HERE.parent / "mabgrasp"
    for p in sorted(src.rglob("*.py")):
        h.update(str(p.relative_to(src)).encode() + b"\0" + p.read_bytes())
    d = Path(tempfile.gettempdir()) / "mabgrasp-numba" / h.hexdigest()[:16]
    os.environ["NUMBA_CACHE_DIR"] = str(d)
    return d
