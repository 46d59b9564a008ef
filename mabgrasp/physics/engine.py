"""MuJoCo as an optional extra: one place imports it and says how to get it."""

from __future__ import annotations

from mabgrasp.errors import MissingExtraError

#: The install command the error names.
EXTRA_HINT = 'pip install "mabgrasp[sim]"'


def require_mujoco():
    """The ``mujoco`` module, or :class:`MissingExtraError` naming the ``sim`` extra."""
    try:
        import mujoco
    except ImportError:
        raise MissingExtraError(f"physics simulation needs MuJoCo, the 'sim' extra: "
                                f"{EXTRA_HINT}") from None
    return mujoco


def engine_version() -> str:
    """``"mujoco X.Y.Z"`` of the installed engine."""
    return f"mujoco {require_mujoco().__version__}"
