"""Telling the user when numba compiles (once per install), for the command line.

mabgrasp's kernels are compiled by numba on first use and cached on disk
(``cache=True``), next to the sources in ``__pycache__`` or, when the package
directory is not writable (a system or read-only install), in numba's per-user
cache directory (``$XDG_CACHE_HOME/numba`` or ``~/.cache/numba``): numba's own
locator chain makes that choice, so mabgrasp sets no ``NUMBA_CACHE_DIR``. A cold
cache costs seconds of compilation that would otherwise look like a hang;
:func:`compile_notice` prints one line on stderr before the first compilation of
the process (numba's ``numba:compile`` event fires only on a cache miss, so warm
runs print nothing).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from typing import TextIO

#: Seconds the first-run notice announces: the first ``mabgrasp plan``'s compile
#: on a 2-core machine (``docs/benchmarks.md``).
PLAN_COMPILE_S = 12

#: The same for a mesh (the 3D kernels, ``docs/meshes.md``): ~41 s of one
#: core's CPU, of which the reward kernel compiles on the second core.
MESH_PLAN_COMPILE_S = 30


def plan_compile_seconds(args) -> float:
    """The notice's estimate for parsed command-line ``args``: a ``plan`` of a
    mesh file (or of several inputs, one a mesh) compiles the 3D kernels."""
    if getattr(args, "command", None) != "plan":
        return PLAN_COMPILE_S
    from mabgrasp.models.registry import model_kind

    specs = [getattr(args, "shape", None), *(getattr(args, "more_shapes", None) or [])]
    if any(isinstance(s, str) and model_kind(s) == "mesh" for s in specs):
        return MESH_PLAN_COMPILE_S
    return PLAN_COMPILE_S


@contextlib.contextmanager
def compile_notice(seconds: float = PLAN_COMPILE_S, stream: TextIO | None = None) -> Iterator[None]:
    """Print ``compiling numba kernels once, ~N s`` before the first compilation.

    Parameters
    ----------
    seconds : float
        The estimate printed.
    stream : file, optional
        Where to print (default: ``sys.stderr`` at the time of the event).
    """
    from numba.core import event

    class _Notice(event.Listener):
        printed = False

        def on_start(self, ev) -> None:
            if not self.printed:
                self.printed = True
                out = stream if stream is not None else sys.stderr
                print(
                    f"mabgrasp: compiling numba kernels once, ~{seconds:.0f} s "
                    "(cached for later runs)",
                    file=out,
                    flush=True,
                )

        def on_end(self, ev) -> None:
            pass

    with event.install_listener("numba:compile", _Notice()):
        yield
