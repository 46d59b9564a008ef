"""Keep numba's on-disk caches honest: salt each kernel module with its imports.

numba caches a ``cache=True`` function under a hash of its *own* source file.
A kernel that calls a function, or reads a constant, from another module keeps
what it was compiled with when only that other module changes: the stale
compiled code is loaded from ``__pycache__`` (in a working tree, and in an
installed copy that ``pip install`` upgrades in place, since pip leaves the
cache files behind). So every module with numba code carries one comment line,

    #: numba cache salt: <digest> (tools/numba_salt.py)

whose digest is a SHA-256 of the source of every ``mabgrasp`` module it
imports, directly or not (salt lines left out). Changing ``mesh/jaws.py``
changes the salt, hence the file, of every kernel module that imports it, and
numba compiles them again.

    python tools/numba_salt.py           # list the modules whose salt is stale (exit 1)
    python tools/numba_salt.py --write   # rewrite the stale salts

``tests/test_numba_salt.py`` runs the check.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "mabgrasp"
SALT_RE = re.compile(r"^#: numba cache salt: [0-9a-f]{16} \(tools/numba_salt\.py\)\n", re.M)
NUMBA_RE = re.compile(r"numba\.(njit|jit|vectorize|guvectorize|cfunc)\b|@njit\b")


def _unsalted(text: str) -> str:
    return SALT_RE.sub("", text)


def _module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(package: Path) -> dict[str, Path]:
    return {_module_name(p, package.parent): p for p in sorted(package.rglob("*.py"))}


def _imports(path: Path, known: dict[str, Path]) -> set[str]:
    """The ``mabgrasp`` modules ``path`` imports anywhere (lazy imports too)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            # A module, or the package holding it (its __init__ runs too).
            while name:
                if name in known:
                    out.add(name)
                name = name.rpartition(".")[0]
    return out


def salts(package: Path = PACKAGE) -> dict[Path, str]:
    """The salt each numba module of ``package`` should carry: {path: 16 hex digits}."""
    known = _modules(package)
    direct = {m: _imports(p, known) for m, p in known.items()}
    text = {m: _unsalted(p.read_text(encoding="utf-8")) for m, p in known.items()}
    out = {}
    for m, p in known.items():
        if not NUMBA_RE.search(text[m]) or not direct[m] - {m}:
            continue  # no numba code, or nothing of mabgrasp imported
        seen, todo = set(), list(direct[m])
        while todo:
            d = todo.pop()
            if d in seen or d == m:
                continue
            seen.add(d)
            todo.extend(direct[d])
        h = hashlib.sha256()
        for d in sorted(seen):
            h.update(d.encode() + b"\0" + text[d].encode() + b"\0")
        out[p] = h.hexdigest()[:16]
    return out


def _with_salt(text: str, salt: str) -> str:
    line = f"#: numba cache salt: {salt} (tools/numba_salt.py)\n"
    if SALT_RE.search(text):
        return SALT_RE.sub(line, text, count=1)
    # Right after the module docstring, before the imports.
    body = ast.parse(text).body
    doc = body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
    at = body[0].end_lineno if doc else 0
    lines = text.splitlines(keepends=True)
    return "".join(lines[:at]) + "\n" + line + "".join(lines[at:]).lstrip("\n")


def stale(package: Path = PACKAGE) -> dict[Path, str]:
    """Numba modules whose salt line is missing or out of date: {path: salt}."""
    out = {}
    for p, salt in salts(package).items():
        m = SALT_RE.search(p.read_text(encoding="utf-8"))
        if m is None or salt not in m.group(0):
            out[p] = salt
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite the stale salts")
    args = ap.parse_args(argv)
    todo = stale()
    # A rewrite changes the file, not its imports' text: one pass settles it,
    # since salts hash their imports with the salt lines left out.
    for p, salt in todo.items():
        if args.write:
            p.write_text(_with_salt(p.read_text(encoding="utf-8"), salt), encoding="utf-8")
        print(f"{'salted' if args.write else 'stale'}: {p.relative_to(ROOT)}")
    return 0 if args.write or not todo else 1


if __name__ == "__main__":
    sys.exit(main())
