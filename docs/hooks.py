"""MkDocs hook: publish the reproduction's figures under ``img/``.

The figures live in ``experiments/out/`` (written by
``python experiments/reproduce.py``); this adds them to the site at build time
so the pages link ``img/original/fig1_normalized_pf.png`` and friends without a
second copy in the repository.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

_ROOT = Path(__file__).resolve().parents[1]
_FIGURES = _ROOT / "experiments" / "out"


def on_files(files, config):
    for png in sorted(_FIGURES.rglob("*.png")):
        rel = png.relative_to(_FIGURES).as_posix()
        if any(part.startswith(".") for part in png.relative_to(_FIGURES).parts):
            continue
        files.append(File.generated(config, f"img/{rel}", abs_src_path=str(png)))
    return files
