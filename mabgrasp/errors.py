"""mabgrasp's exception hierarchy.

Every error that mabgrasp raises on purpose derives from :class:`MabgraspError`, so
callers can catch one type. Configuration errors also derive from ``ValueError``,
so ``except ValueError`` keeps working for parameter checks.
"""

from __future__ import annotations

import math
import numbers


class MabgraspError(Exception):
    """Base class of all mabgrasp errors."""


class ConfigError(MabgraspError, ValueError):
    """A parameter is out of range or of the wrong kind. The message names it."""


class ShapeError(MabgraspError):
    """A silhouette could not be read or is unusable (empty, fills the frame, ...)."""


class MeshError(ShapeError, ValueError):
    """A mesh could not be read or is unusable (not a mesh, empty, non-finite,
    in millimetres, too large, no grasp fits the gripper), or a gripper file is
    invalid. The message is one line and names the file or setting."""


class DatasetError(ShapeError):
    """A dataset folder is missing, empty or its file names do not parse."""


class GittinsError(MabgraspError):
    """A Gittins-index table could not be built, loaded or queried."""


class ClusterError(MabgraspError):
    """A Ray cluster could not be reached, started or stopped."""


class JobError(MabgraspError):
    """A submitted job is unknown, failed, or its result cannot be read."""


class PlacementError(ClusterError):
    """A Ray cluster cannot reserve the placement group a plan's actors need: it is
    too small for it (raised at once), or too busy to free it within the setup
    timeout. The message is one line: what was asked and what the cluster has."""


class AuthError(ClusterError):
    """The cluster refused the request: missing or wrong authentication token."""


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> None:
    """Raise :class:`ConfigError` naming ``name`` unless ``value`` is finite and > 0.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : float
        The value to check.
    allow_zero : bool
        Accept 0 as well.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be finite, got {value!r}")
    if v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name} must be {bound}, got {value!r}")


def check_int(name: str, value: object, low: int | None = None) -> int:
    """``value`` as an ``int``, or :class:`ConfigError` naming ``name``.

    Accepts Python and numpy integers and integral finite floats (``3.0``);
    rejects booleans, other types, fractions and values below ``low``.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
    low : int, optional
        Smallest value allowed.

    Returns
    -------
    int
    """
    # A plain int (the common case: policies check k at every decision) skips
    # the abstract-base-class tests, which cost about a microsecond.
    ok = type(value) is int
    if not ok:
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
        if ok and not isinstance(value, numbers.Integral):
            v = float(value)
            ok = math.isfinite(v) and v.is_integer()
    if not ok or (low is not None and value < low):
        what = "an integer" if low is None else f"an integer >= {low}"
        raise ConfigError(f"{name} must be {what}, got {value!r}")
    return int(value)


def check_real(name: str, value: object, low: float | None = None, high: float | None = None,
               *, low_open: bool = False, high_open: bool = False) -> float:
    """``value`` as a finite ``float`` in the given range, or :class:`ConfigError`.

    Accepts Python and numpy reals; rejects booleans, other types, NaN and
    infinities.

    Parameters
    ----------
    name : str
        Parameter name used in the message.
    value : object
    low, high : float, optional
        Bounds of the allowed range.
    low_open, high_open : bool
        Exclude the bound itself (``(low, ...``, ``..., high)``).

    Returns
    -------
    float
    """
    ok = type(value) is float or type(value) is int
    if not ok:
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    try:
        v = float(value) if ok else math.nan
    except OverflowError:
        v = math.inf
    if ok and math.isfinite(v):
        below = low is not None and (v < low or (low_open and v == low))
        above = high is not None and (v > high or (high_open and v == high))
        if not (below or above):
            return v
    if low is not None and high is not None:
        what = f"a number in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    elif low is not None:
        what = f"a number {'>' if low_open else '>='} {low:g}"
    elif high is not None:
        what = f"a number {'<' if high_open else '<='} {high:g}"
    else:
        what = "a finite number"
    raise ConfigError(f"{name} must be {what}, got {value!r}")


def check_bool(name: str, value: object) -> bool:
    """``value`` if it is a ``bool``, or :class:`ConfigError` naming ``name``
    (``1``, ``"true"`` and numpy booleans are refused: a configuration says
    ``true`` or ``false``)."""
    if not isinstance(value, bool):
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    return value


def one_line(text: object, limit: int = 300) -> str:
    """``text`` with its whitespace collapsed, cut to at most ``limit`` characters
    (default 300; error messages from Ray and the Jobs API can span pages)."""
    flat = " ".join(str(text).split())
    return flat if len(flat) <= limit else flat[: limit - 3] + "..."


class MissingExtraError(MabgraspError):
    """An optional dependency is not installed; the message names the extra to install."""


class SimulationError(MabgraspError):
    """A physics check cannot run: its input is not a plan, or its object has changed."""
