"""The physical trial's parameters (:class:`TrialConfig`), all in SI units.

The defaults describe a small tabletop object and a parallel-jaw gripper of the
kind used in lift-and-shake checks of grasp planners (the VGN benchmark, Breyer
et al., CoRL 2020, closes at a set force and lifts 10 cm):

* the planner's grid cell is ``cell_size`` = 2.5 mm, so the 40-cell workspace is
  10 cm across and a Kimia-99 silhouette (about 30 cells long) 7-8 cm;
* the silhouette is extruded into a prism ``thickness`` = 3 cm tall lying on a
  table, of density 1000 kg/m^3 (a 30-60 g object);
* the pads are 5 mm thick (along the grasp axis), 1.5 cm wide, 2 cm tall,
  centred at half the prism's height; they close at up to 0.25 m/s and squeeze
  with at most ``grip_force`` = 10 N (a position servo with a force limit);
* the gripper lifts 10 cm in 0.5 s (a cosine profile, peak acceleration
  2 m/s^2), then shakes along x, y and z in turn: one period of
  ``A (1 - cos 2 pi f t) / 2`` at ``shake_freq`` = 4 Hz with peak acceleration
  ``shake_accel`` = 5 m/s^2 (amplitude ``2 a / (2 pi f)^2`` = 1.6 cm);
* success: after the shake, both pads still touch the object and its centre of
  mass is at least half the lift above where it started.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from mabgrasp.errors import ConfigError, check_real


@dataclass(frozen=True)
class TrialConfig:
    """One physical trial's setting (see the module docstring for the defaults).

    Parameters
    ----------
    cell_size : float
        Metres per planner grid cell.
    thickness : float
        Height of the extruded prism (m).
    density : float
        Object density (kg/m^3).
    table_friction : float
        Friction coefficient between the object and the table.
    grip_force : float
        The servo's force limit (N): the squeeze once the pads touch.
    close_speed : float
        Pad closing speed (m/s) before contact (set by the joint damping).
    max_opening : float
        Widest the pads open (m); objects wider along the axis fail ("too_wide").
    pad_thickness, pad_width, pad_height : float
        Pad box size (m) along the axis, across it and vertically.
    lift_height, lift_time : float
        Lift (m) and its duration (s).
    shake_accel, shake_freq : float
        Peak acceleration (m/s^2) and frequency (Hz) of the shake on each axis.
    timestep : float
        Simulation step (s).
    impratio : float
        MuJoCo's frictional-to-normal impedance ratio (elliptic cones): > 1
        makes friction stiffer, which MuJoCo's documentation recommends for
        grasping so that held objects do not creep.
    outline_tolerance : float
        Douglas-Peucker tolerance of the silhouette's outline (cells).
    """

    cell_size: float = 0.0025
    thickness: float = 0.03
    density: float = 1000.0
    table_friction: float = 0.5
    grip_force: float = 10.0
    close_speed: float = 0.25
    max_opening: float = 0.14
    pad_thickness: float = 0.005
    pad_width: float = 0.015
    pad_height: float = 0.02
    lift_height: float = 0.10
    lift_time: float = 0.5
    shake_accel: float = 5.0
    shake_freq: float = 4.0
    timestep: float = 0.002
    impratio: float = 10.0
    outline_tolerance: float = 0.3

    def __post_init__(self) -> None:
        for name in (
            "cell_size",
            "thickness",
            "density",
            "grip_force",
            "close_speed",
            "max_opening",
            "pad_thickness",
            "pad_width",
            "pad_height",
            "lift_height",
            "lift_time",
            "shake_freq",
            "timestep",
            "impratio",
            "outline_tolerance",
        ):
            object.__setattr__(
                self, name, check_real(name, getattr(self, name), 0.0, low_open=True)
            )
        for name in ("table_friction", "shake_accel"):
            object.__setattr__(self, name, check_real(name, getattr(self, name), 0.0))
        if self.pad_height >= self.thickness:
            raise ConfigError(
                f"pad_height ({self.pad_height} m) must be below the prism's "
                f"thickness ({self.thickness} m): the pads would touch the table"
            )

    @property
    def shake_amplitude(self) -> float:
        """Peak-to-peak displacement (m) of the shake on each axis."""
        return 2.0 * self.shake_accel / (2.0 * math.pi * self.shake_freq) ** 2

    def to_dict(self) -> dict:
        return asdict(self)
