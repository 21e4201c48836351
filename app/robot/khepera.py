"""The Khepera II-like robot's fixed parameters.

Units: mm, mm/s, radians.  Angles are measured counter-clockwise from the robot's
heading, so positive is to the left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


def _deg(values: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


@dataclass(frozen=True, slots=True)
class RobotSpec:
    """Body, drive, sensor and gripper geometry of the simulated Khepera II.

    ``sensor_angles`` are the directions of the eight IR/light sensors in Khepera II
    order: 0 left (90°), 1 front-left (45°), 2 front-left (10°), 3 front-right (-10°),
    4 front-right (-45°), 5 right (-90°), 6 back-right (-170°), 7 back-left (170°).
    Each sensor sits on the rim of the body and looks outward along its angle.
    """

    radius: float = 35.0
    """Body radius in mm (Khepera II is 70 mm across)."""
    wheel_base: float = 53.0
    """Distance between the wheels in mm."""
    top_speed: float = 100.0
    """Wheel speed in mm/s that a command of 1.0 means."""
    mass: float = 80.0
    """Body mass in grams."""
    sensor_angles: tuple[float, ...] = field(
        default_factory=lambda: _deg((90.0, 45.0, 10.0, -10.0, -45.0, -90.0, -170.0, 170.0))
    )
    ir_range: float = 60.0
    """IR readings fall to 0 at this distance (mm) from the body's rim."""
    grip_reach: float = 25.0
    """How far (mm) in front of the rim an object's edge may be and still be gripped."""
    grip_half_width: float = 15.0
    """How far (mm) to either side of the heading an object's centre may be to be gripped."""

    def body_velocity(self, left: float, right: float) -> tuple[float, float]:
        """Forward speed (mm/s) and turn rate (rad/s, + = left) for wheel fractions.

        ``left`` and ``right`` are clipped to [-1, 1] first, as the motors would.
        """
        vl = min(1.0, max(-1.0, left)) * self.top_speed
        vr = min(1.0, max(-1.0, right)) * self.top_speed
        return (vl + vr) / 2.0, (vr - vl) / self.wheel_base


KHEPERA_II = RobotSpec()
"""The default robot."""
