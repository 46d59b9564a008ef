"""The arguments of ``mabgrasp plan``, shared by the command line and the jobs
client (which checks a job's plan arguments before submitting it), so neither
needs the other.
"""

from __future__ import annotations

import argparse
import re

from mabgrasp.cli.argtypes import positive_float as _positive_float
from mabgrasp.cli.argtypes import positive_int as _positive_int

__all__ = ["ArgumentParser", "add_plan_arguments"]


_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"

#: A negative number, or a list of numbers that starts with one (``-1,1,1`` of
#: ``--pose-cov``, ``-2e-3;0;0``): a value, never an option. argparse's own
#: pattern knows plain negative numbers only and reads a list as a flag.
NEGATIVE_NUMBERS = re.compile(rf"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?:[,;]\s*{_NUMBER})*$")


class ArgumentParser(argparse.ArgumentParser):
    """argparse with mabgrasp's error form (one line on stderr, exit code 2), and
    negative-number lists read as values (:data:`NEGATIVE_NUMBERS`)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBERS

    def error(self, message):
        self.exit(2, f"mabgrasp: error: {message}\n")


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``plan`` (shared with ``submit``)."""
    from mabgrasp.cli.config_cmd import add_config_arguments

    p.add_argument("shape", help="image file, folder of images (batch), or built-in shape name")
    p.add_argument(
        "more_shapes",
        nargs="*",
        metavar="SHAPE",
        help="more files or folders: every object is planned as a Ray task",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--plot",
        metavar="PNG",
        default=None,
        help="save the GPIS-Blur picture and the input image with the chosen grasp",
    )
    p.add_argument(
        "--pixel-size",
        metavar="METRES",
        type=_positive_float,
        default=None,
        help="size of one input-image pixel in metres: adds the grasp in metres",
    )
    p.add_argument(
        "--top",
        metavar="N",
        type=_positive_int,
        default=None,
        help="also report the N grasps of highest posterior mean",
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument(
        "--out",
        metavar="JSONL",
        default=None,
        help="with many objects: append one line per object here; a rerun skips "
        "the objects already in it",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="with --out: plan again the objects whose stored line is a failure "
        "(without it a rerun skips them and exits 1 while any remain)",
    )
    p.add_argument(
        "--address", default=None, help="Ray cluster address to join (default: start a local one)"
    )
    add_config_arguments(p)
