"""Refusing problems that cannot fit in memory, before allocating them.

The GPIS works on the full ``(M^2, M^2)`` posterior covariance (the paper's
exact sampling by Cholesky), so its memory grows as ``M^4``: ``--grid 200`` asks
for (200, 200, 200, 200) float64 arrays, 12.8 GB each, and was killed by the
kernel's out-of-memory killer. :func:`check_problem_fits` turns that into a
one-line :class:`~mabgrasp.errors.ConfigError` naming the size.
"""

from __future__ import annotations

from mabgrasp.errors import ConfigError

#: Peak number of (M^2, M^2) float64 arrays alive while the GPIS is fitted: the
#: grid kernel, the kernel against the observed cells, its observed block, the
#: triangular solve, the rank-k update, the jittered copy and its Cholesky factor.
GPIS_PEAK_MATRICES = 7

#: Bytes per candidate grasp over a plan: candidates (3 float64), the posterior and
#: pull counts (3), the Thompson index (4 float64 + 7 int64), traces and scratch.
BYTES_PER_GRASP = 160


def problem_bytes(grid_size: int, n_grasps: int) -> int:
    """Estimated peak bytes of building and planning one problem.

    Parameters
    ----------
    grid_size : int
        Workspace size ``M``.
    n_grasps : int
        Candidate grasps ``K``.
    """
    cells = int(grid_size) ** 2
    return GPIS_PEAK_MATRICES * cells * cells * 8 + BYTES_PER_GRASP * int(n_grasps)


def available_bytes() -> int:
    """Memory the system can give this process now (psutil's ``available``)."""
    import psutil

    return int(psutil.virtual_memory().available)


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def check_problem_fits(grid_size: int, n_grasps: int, available: int | None = None) -> None:
    """Raise :class:`ConfigError` when a problem would not fit in memory.

    Parameters
    ----------
    grid_size : int
        Workspace size ``M``.
    n_grasps : int
        Candidate grasps ``K``.
    available : int, optional
        Bytes available; :func:`available_bytes` when omitted.
    """
    need = problem_bytes(grid_size, n_grasps)
    have = available_bytes() if available is None else int(available)
    if need <= have:
        return
    cells = int(grid_size) ** 2
    gpis = GPIS_PEAK_MATRICES * cells * cells * 8
    if gpis >= need / 2:
        raise ConfigError(
            f"grid {grid_size} needs ~{_gb(need)} of memory (the GPIS covariance is "
            f"({cells}, {cells}) float64, {_gb(cells * cells * 8)} a copy) but "
            f"{_gb(have)} is available; use a smaller --grid")
    raise ConfigError(
        f"{n_grasps} grasps need ~{_gb(need)} of memory but {_gb(have)} is available; "
        "use fewer --grasps")
