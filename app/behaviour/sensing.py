"""Small pure helpers the modules share: sensor groups, door look-ups and the wheel rule.

Sensor order is Khepera II's (see :class:`~app.core.percept.Percept`): 0 left, 1
front-left 45°, 2 front-left, 3 front-right, 4 front-right 45°, 5 right, 6 back-right,
7 back-left.
"""

from __future__ import annotations

from collections.abc import Callable

from app.core.percept import BLACK, IR_SENSOR_COUNT, DoorSighting, MotorCommand, Percept

LEFT_SIDE = (0, 1, 2)
"""Sensors that face the robot's left half (left, 45° left, front-left)."""
RIGHT_SIDE = (3, 4, 5)
"""Sensors that face the robot's right half (front-right, 45° right, right)."""
FRONT = (2, 3)
"""The two sensors that look straight ahead."""


def check_percept(percept: Percept) -> None:
    """Raise ``ValueError`` unless the percept has eight IR and eight light readings."""
    if len(percept.ir) != IR_SENSOR_COUNT or len(percept.light) != IR_SENSOR_COUNT:
        raise ValueError(
            f"a percept needs {IR_SENSOR_COUNT} IR and {IR_SENSOR_COUNT} light readings, "
            f"got {len(percept.ir)} and {len(percept.light)}"
        )


def side_levels(values: tuple[float, ...]) -> tuple[float, float]:
    """The strongest reading on the left half and on the right half (0..1023 each)."""
    return max(values[i] for i in LEFT_SIDE), max(values[i] for i in RIGHT_SIDE)


def largest_door(percept: Percept, colour: str) -> DoorSighting | None:
    """The nearest (largest) sighting of a door of ``colour``, or ``None``."""
    # Vision lists doors nearest first, so the first match is the largest.
    for door in percept.doors:
        if door.colour == colour:
            return door
    return None


def largest_open_door(percept: Percept) -> DoorSighting | None:
    """The nearest (largest) door that is not black (not closed), or ``None``."""
    for door in percept.doors:
        if door.colour != BLACK:
            return door
    return None


def clip_unit(value: float) -> float:
    """``value`` clipped to [-1, 1] (the range of a wheel-speed fraction)."""
    return min(max(value, -1.0), 1.0)


def wheels(forward: float, turn: float) -> MotorCommand:
    """Differential drive: ``forward`` speed plus ``turn`` (positive = turn left).

    Both are fractions of the top wheel speed; left = forward - turn, right =
    forward + turn, each clipped to [-1, 1].  So a positive turn makes the right wheel
    faster and the robot turns counter-clockwise, matching the sign of a door bearing.
    """
    return MotorCommand(clip_unit(forward - turn), clip_unit(forward + turn))


def steady(forward: float, turn: float) -> Callable[[Percept], MotorCommand]:
    """An action that sets the same :func:`wheels` whatever the percept (a scan turn, a
    straight drive)."""
    command = wheels(forward, turn)

    def act(_: Percept) -> MotorCommand:
        return command

    return act


def ir_centring_turn(percept: Percept, gain: float) -> float:
    """A turn away from the nearer side wall: positive (left) when the right is closer."""
    left, right = side_levels(percept.ir)
    return gain * (right - left)
