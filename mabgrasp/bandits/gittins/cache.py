"""The disk cache of Gittins tables: :func:`load_table` loads the table of a
discount factor, or builds it and stores it atomically, and :func:`build_notice`
says up front when that build will be slow."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from mabgrasp.bandits.gittins.params import (
    _check_gamma,
    _check_max_n,
    build_seconds,
    default_max_n,
)
from mabgrasp.bandits.gittins.table import ALGORITHM_VERSION, GittinsTable, build_table
from mabgrasp.errors import GittinsError


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/mabgrasp/gittins``, or ``~/.cache/mabgrasp/gittins``.

    A relative ``XDG_CACHE_HOME`` is ignored, as the XDG base-directory
    specification asks.
    """
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "mabgrasp" / "gittins"


def _cache_path(cache_dir: Path, gamma: float, max_n: int) -> Path:
    # repr() of a float round-trips exactly, so distinct gammas never share a file.
    return cache_dir / f"gittins-v{ALGORITHM_VERSION}-gamma{gamma!r}-n{max_n}.npz"


def _save(path: Path, tab: GittinsTable) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    # Temp file in the same directory + os.replace: readers see either the old
    # file or the complete new one, never a partial write.
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(
                fh,
                version=np.int64(tab.version),
                gamma=np.float64(tab.gamma),
                max_n=np.int64(tab.max_n),
                table=tab.table,
                error_bound=np.float64(tab.error_bound),
                error_estimate=np.float64(tab.error_estimate),
                horizon=np.int64(tab.horizon),
                n_lambda=np.int64(tab.n_lambda),
            )
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _load(path: Path, gamma: float, max_n: int) -> GittinsTable:
    try:
        with np.load(path, allow_pickle=False) as z:
            version = int(z["version"])
            g = float(z["gamma"])
            n = int(z["max_n"])
            table = np.array(z["table"], dtype=np.float64)
            eb = float(z["error_bound"])
            ee = float(z["error_estimate"])
            horizon = int(z["horizon"])
            n_lambda = int(z["n_lambda"])
    except Exception as exc:  # zip, key and value errors all mean "unusable"
        raise GittinsError(f"unreadable Gittins table {path}: {exc}") from exc
    if version != ALGORITHM_VERSION or g != gamma or n != max_n:
        raise GittinsError(f"Gittins table {path} is for other parameters")
    if table.shape != (max_n, max_n):
        raise GittinsError(f"Gittins table {path} has shape {table.shape}")
    a, b = np.meshgrid(np.arange(max_n), np.arange(max_n), indexing="ij")
    valid = (a >= 1) & (b >= 1) & (a + b <= max_n)
    vals = table[valid]
    if not (np.all(np.isfinite(vals)) and np.all((vals > 0) & (vals < 1))):
        raise GittinsError(f"Gittins table {path} holds invalid values")
    return GittinsTable(
        gamma=g,
        max_n=n,
        table=table,
        error_bound=eb,
        error_estimate=ee,
        horizon=horizon,
        n_lambda=n_lambda,
    )


#: Builds estimated to take longer than this show a progress bar by default.
SLOW_BUILD_S = 3.0


def is_cached(
    gamma: float, max_n: int | None = None, cache_dir: str | os.PathLike[str] | None = None
) -> bool:
    """Whether :func:`load_table` finds a cached file (it does not check its contents)."""
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    cdir = default_cache_dir() if cache_dir is None else Path(cache_dir)
    return _cache_path(cdir, g, n).exists()


def build_notice(
    gamma: float, max_n: int | None = None, cache_dir: str | os.PathLike[str] | None = None
) -> str | None:
    """A one-line warning when the table for ``gamma`` is not cached and its
    build will take longer than :data:`SLOW_BUILD_S`; None otherwise."""
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    if is_cached(g, n, cache_dir):
        return None
    t = build_seconds(g, n)
    if t <= SLOW_BUILD_S:
        return None
    when = f"~{t:.0f} s" if t < 120 else f"~{t / 60:.0f} min" if t < 7200 else f"~{t / 3600:.0f} h"
    return (
        f"building the Gittins table for gamma {g:g} (alpha + beta <= {n}) takes {when} "
        "on two cores, once (then cached); a smaller gamma is much faster"
    )


def load_table(
    gamma: float,
    max_n: int | None = None,
    *,
    cache_dir: str | os.PathLike[str] | None = None,
    build: bool = True,
    progress: bool | None = None,
) -> GittinsTable:
    """Load the table for ``gamma`` from the disk cache, building it if needed.

    Files are ``.npz`` named after the algorithm version, ``gamma`` and
    ``max_n``. A missing, unreadable or inconsistent file is rebuilt and
    replaced atomically (temporary file in the same directory, then
    ``os.replace``); if the cache cannot be written, a warning is issued and
    the freshly built table is returned anyway.

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).
    max_n : int, optional
        Largest ``alpha + beta``; default :func:`default_max_n`.
    cache_dir : path-like, optional
        Cache directory; default :func:`default_cache_dir`.
    build : bool
        Build (and cache) the table when no usable file exists. If False, raise.
    progress : bool, optional
        Show a tqdm progress bar (with its ETA) while building; by default when
        the build is estimated to take more than :data:`SLOW_BUILD_S` seconds
        (:func:`build_seconds`).

    Returns
    -------
    GittinsTable

    Raises
    ------
    GittinsError
        If no usable cached table exists and ``build`` is False.
    """
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    cdir = default_cache_dir() if cache_dir is None else Path(cache_dir)
    path = _cache_path(cdir, g, n)
    if path.exists():
        try:
            return _load(path, g, n)
        except GittinsError:
            if not build:
                raise
    elif not build:
        raise GittinsError(f"no cached Gittins table {path} and build=False")
    if progress is None:
        progress = build_seconds(g, n) > SLOW_BUILD_S
    tab = build_table(g, n, progress=bool(progress))
    try:
        _save(path, tab)
    except OSError as exc:
        # A read-only or full cache must not make the table unusable.
        warnings.warn(f"could not cache the Gittins table at {path}: {exc}", stacklevel=2)
    return tab
