"""Parallel-jaw grippers as data: a table of presets and a file loader.

A gripper is what the 3D grasp model needs to know of the hand: how wide it
opens, the size of its finger pads, how long its fingers are before the palm,
and the narrowest object it holds. Figures of the presets are rounded from the
makers' data sheets (Robotiq 2F-85: 85 mm stroke, 22 mm pads; Franka Hand:
80 mm stroke, ~18 mm pads, fingers ~45 mm from the palm face; Dex-Net 1.0's
ABB YuMi-like "yumi": 50 mm stroke) and are meant as sensible defaults, not
calibrations.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

from mabgrasp.errors import ConfigError, MeshError, check_real

__all__ = ["GRIPPERS", "Gripper", "load_gripper"]


@dataclass(frozen=True)
class Gripper:
    """A parallel-jaw gripper (all lengths in metres).

    Attributes
    ----------
    name : str
    max_width : float
        Largest opening between the pads.
    min_width : float
        Narrowest object the pads hold (pad compliance and finger-tip rounding,
        as Dex-Net's ``min_contact_dist``): contacts closer fail.
    pad_width : float
        Pad size across the closing plane (along ``axis x approach``).
    pad_height : float
        Pad size along the approach direction; the grasp centre is the pad centre.
    pad_depth : float
        Finger thickness along the closing axis (outside the pad face).
    finger_length : float
        From the pad centre back to the palm face along the approach. The palm
        and the arm behind it are taken to fill the gripper's cross-section all
        the way back (the path the hand came along), so no palm depth is needed.
    """

    name: str
    max_width: float
    min_width: float
    pad_width: float
    pad_height: float
    pad_depth: float
    finger_length: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("a gripper needs a name")
        for f in fields(self):
            if f.name == "name":
                continue
            v = getattr(self, f.name)
            try:
                check_real(
                    f"gripper {self.name!r} {f.name}", v, 0.0, 1.0, low_open=f.name != "min_width"
                )
            except ConfigError as exc:
                raise MeshError(str(exc)) from None
            object.__setattr__(self, f.name, float(v))
        if self.min_width >= self.max_width:
            raise MeshError(
                f"gripper {self.name!r}: min_width {self.min_width:g} m must be "
                f"below max_width {self.max_width:g} m"
            )
        if self.finger_length < 0.5 * self.pad_height:
            raise MeshError(f"gripper {self.name!r}: finger_length must be >= pad_height / 2")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: Presets by name (see the module docstring for sources).
GRIPPERS: dict[str, Gripper] = {
    g.name: g
    for g in (
        Gripper(
            "robotiq-2f85",
            max_width=0.085,
            min_width=0.002,
            pad_width=0.022,
            pad_height=0.037,
            pad_depth=0.008,
            finger_length=0.045,
        ),
        Gripper(
            "franka",
            max_width=0.08,
            min_width=0.002,
            pad_width=0.018,
            pad_height=0.02,
            pad_depth=0.008,
            finger_length=0.045,
        ),
        Gripper(
            "yumi",
            max_width=0.05,
            min_width=0.002,
            pad_width=0.02,
            pad_height=0.02,
            pad_depth=0.005,
            finger_length=0.03,
        ),
    )
}


def load_gripper(spec: str | Path | Gripper) -> Gripper:
    """A gripper by preset name, or from a TOML or JSON file of its fields.

    Parameters
    ----------
    spec : str, Path or Gripper
        A key of :data:`GRIPPERS`, or a ``.toml`` / ``.json`` file with the
        fields of :class:`Gripper` (``name`` defaults to the file's stem).

    Returns
    -------
    Gripper
    """
    if isinstance(spec, Gripper):
        return spec
    key = str(spec)
    if key in GRIPPERS:
        return GRIPPERS[key]
    path = Path(key)
    if path.suffix.lower() not in (".toml", ".json"):
        raise MeshError(
            f"unknown gripper {key!r} (presets: {', '.join(sorted(GRIPPERS))}; "
            "or a .toml / .json file)"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise MeshError(f"cannot read gripper file {key}: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise MeshError(f"gripper file {key} does not parse: {exc}") from None
    if not isinstance(data, dict):
        raise MeshError(f"gripper file {key} must hold a table of fields")
    data.setdefault("name", path.stem)
    known = {f.name for f in fields(Gripper)}
    unknown = sorted(set(data) - known)
    missing = sorted(known - set(data))
    if unknown or missing:
        raise MeshError(f"gripper file {key}: unknown fields {unknown}, missing {missing}")
    try:
        return Gripper(**data)
    except ConfigError as exc:
        raise MeshError(f"gripper file {key}: {exc}") from None
