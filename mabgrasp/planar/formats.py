"""Planar input files: the image endings read, and the dataset naming conventions.

A leaf module (no other mabgrasp import), so the model registry can route
inputs without loading the pipeline.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

__all__ = ["IMAGE_SUFFIXES", "dataset_order", "parse_label"]

#: Image file endings read as silhouettes (OpenCV's decoders).
IMAGE_SUFFIXES = frozenset(
    {".png", ".gif", ".bmp", ".pgm", ".pbm", ".ppm", ".jpg", ".jpeg", ".tif", ".tiff"}
)

_KIMIA = re.compile(r"^trainimage(\d+)_(\d+)\.\w+$", re.IGNORECASE)
_MPEG7 = re.compile(r"^(.+)-(\d+)\.\w+$")


def parse_label(filename: str) -> str | None:
    """Class label from a dataset file name.

    ``trainimage<class>_<n>.png`` (Brown/Kimia-99) gives ``<class>``;
    ``<class>-<n>.gif`` (MPEG-7 CE-Shape-1) gives ``<class>``; otherwise None.
    """
    m = _KIMIA.match(filename)
    if m:
        return m.group(1)
    m = _MPEG7.match(filename)
    if m:
        return m.group(1)
    return None


def dataset_order(files: Iterable[Path]) -> list[Path]:
    """``files`` sorted by (class label, the numbers in the name, name)."""

    def key(p: Path):
        nums = [int(t) for t in re.findall(r"\d+", p.stem)]
        return (parse_label(p.name) or "", nums, p.name)

    return sorted(files, key=key)
