"""Parameters of a Gittins computation: their checks, and the sizes and build
time they imply.

The truncation depth ``H`` of a tolerance (:func:`_horizon`), the largest
``alpha + beta`` tabulated by default (:func:`default_max_n`), the number of
retirement rates a build can afford (:func:`_default_n_lambda`) and the wall
time of a build (:func:`build_seconds`).
"""

from __future__ import annotations

import math

import numpy as np

from mabgrasp.errors import ConfigError, check_int

# gamma**H at the truncation depth for the default tolerance (see _horizon).
_TOL_TO_TAIL = 2000.0


# --------------------------------------------------------------------------- checks


def _check_gamma(gamma: float) -> float:
    if isinstance(gamma, bool):
        raise ConfigError(f"gamma must be a number in (0, 1), got {gamma!r}")
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise ConfigError(f"gamma must be a number in (0, 1), got {gamma!r}") from None
    if not (math.isfinite(g) and 0.0 < g < 1.0):
        raise ConfigError(f"gamma must lie in the open interval (0, 1), got {gamma!r}")
    return g


def _check_params(name: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{name} must be a positive real number or array, got {value!r}"
        ) from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if not np.all(arr > 0):
        raise ConfigError(f"{name} must be > 0, got {value!r}")
    return arr


def _check_max_n(max_n: object) -> int:
    return check_int("max_n", max_n, 2)


# --------------------------------------------------------------------------- sizes


def _horizon(gamma: float, tol: float) -> int:
    """Extra lattice depth ``H`` below the deepest state of interest.

    Learning is switched off ``H`` pulls ahead, where the discount weight is
    ``gamma**H ~ 2000 * tol``. Measured for gamma in [0.9, 0.999]: the index
    then moves by at most about ``5e-5 * gamma**H`` (``~ tol / 10``) when ``H``
    is doubled.
    """
    tail = min(0.5, _TOL_TO_TAIL * tol)
    return int(math.ceil(math.log(tail) / math.log(gamma))) + 16


def default_max_n(gamma: float) -> int:
    """Largest ``alpha + beta`` tabulated exactly by :func:`load_table` by default.

    1000 for ``gamma <= 0.99``; 300 for ``0.99 < gamma <= 0.999``; 100 up to
    0.9995 and 20 beyond. The truncation depth ``H`` grows like
    ``1 / (1 - gamma)`` and a build costs ``n_lambda * (max_n + H)**2 / 2``
    lattice updates, so at ``gamma = 0.999`` (``H = 6228``) a 300 table already
    takes ~40 s on two cores, and builds above 0.9995 take minutes (growing like
    ``(1 - gamma)**-2``). :meth:`GittinsTable.index` uses the Brezzi–Lai
    approximation outside the region; :func:`gittins_index` serves single
    states exactly for any ``gamma``.

    Parameters
    ----------
    gamma : float
        Discount factor in (0, 1).

    Returns
    -------
    int
        The default ``max_n``.
    """
    g = _check_gamma(gamma)
    if g <= 0.99:
        return 1000
    if g <= 0.999:
        return 300
    if g <= 0.9995:
        return 100
    return 20


# Lattice updates one build may spend by default: ~40 s on two cores.
_WORK_BUDGET = 9e10


def _rates_affordable(K: int) -> float:
    return _WORK_BUDGET / (0.5 * K * K)


def _default_n_lambda(K: int) -> int:
    """Grid size for a lattice of depth ``K``: the finest power of two in
    [4096, 16384] within the work budget (4096 even beyond it, for accuracy).

    Measured at gamma = 0.99: max error 7e-6 / 5e-7 / 1e-7 with 2048 / 4096 /
    8192 rates for max_n = 30, and 1.5e-6 / 2.2e-7 with 8192 / 16384 for
    max_n = 1000 (deep states have small exploration bonuses and need a finer
    grid).
    """
    r = _rates_affordable(K)
    return int(min(16384, max(4096, 2 ** math.floor(math.log2(max(r, 1.0))))))


#: Lattice updates a second of a table build on a 2-core machine: the rate
#: :func:`build_seconds` assumes, from the builds of
#: ``experiments/bench_gittins.py`` (``docs/benchmarks.md``).
_UPDATES_PER_S = 1.2e9


def build_seconds(gamma: float, max_n: int | None = None, *, tol: float = 1e-6) -> float:
    """Rough wall time of :func:`build_table` on two vCPUs, in seconds.

    A build costs ``n_lambda * (max_n + H)**2 / 2`` lattice updates (``H`` from
    :func:`_horizon`); the rate is the measured one. Good to a factor of ~2
    (machine load), enough to warn before minutes of silence.

    Parameters
    ----------
    gamma : float
    max_n : int, optional
        Default :func:`default_max_n`.
    tol : float
    """
    g = _check_gamma(gamma)
    n = default_max_n(g) if max_n is None else _check_max_n(max_n)
    k = n - 2 + _horizon(g, float(tol))
    return _default_n_lambda(k) * 0.5 * k * k / _UPDATES_PER_S
