"""argparse value types shared by the command-line modules."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def _number(text: str, cast: Callable[[str], float], what: str):
    try:
        return cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None


def positive_int(text: str) -> int:
    v = _number(text, int, "an integer")
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def open_unit(text: str) -> float:
    v = _number(text, float, "a number")
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {v}")
    return v


def port(text: str) -> int:
    v = _number(text, int, "a port number")
    if not 1024 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 1024..65535, got {v}")
    return v


def seconds(text: str) -> float:
    v = _number(text, float, "seconds")
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return v


def positive_float(text: str) -> float:
    v = _number(text, float, "a number")
    if not 0.0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v
