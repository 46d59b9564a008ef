"""MuJoCo as an optional extra: one place imports it and says how to get it."""

from __future__ import annotations

import os

from mabgrasp.errors import MissingExtraError

#: The install command the error names.
EXTRA_HINT = 'pip install "mabgrasp[sim]"'


def require_mujoco():
    """The ``mujoco`` module, or :class:`MissingExtraError` naming the ``sim`` extra."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        # MuJoCo picks its OpenGL backend when first imported; without a display
        # only an offscreen one (EGL here) can render pictures. Simulation needs none.
        os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco
    except ImportError:
        raise MissingExtraError(
            f"physics simulation needs MuJoCo, the 'sim' extra: {EXTRA_HINT}"
        ) from None
    if mujoco.get_mju_user_warning() is None:
        # MuJoCo's default handler prints to stdout and appends to MUJOCO_LOG.TXT
        # in the working directory; a trial that goes unstable is already
        # reported as such (mabgrasp.physics.trial), so its warnings are dropped.
        mujoco.set_mju_user_warning(_quiet)
    return mujoco


def _quiet(message: str) -> None:
    """A MuJoCo warning handler that drops the message (see :func:`require_mujoco`)."""


def engine_version() -> str:
    """``"mujoco X.Y.Z"`` of the installed engine."""
    return f"mujoco {require_mujoco().__version__}"
