"""Scripted percepts for the module tests."""

from __future__ import annotations

from app.core.percept import DoorSighting, Percept

QUIET = (0.0,) * 8


def percept(
    *,
    ir: tuple[float, ...] = QUIET,
    light: tuple[float, ...] = QUIET,
    doors: tuple[DoorSighting, ...] = (),
    holding: bool = False,
    object_in_reach: bool = False,
    room: str | None = "corridor",
) -> Percept:
    """A percept with quiet sensors unless told otherwise; the robot believes it is in ``room``."""
    return Percept(
        ir=ir,
        light=light,
        doors=doors,
        holding=holding,
        object_in_reach=object_in_reach,
        believed_room=room,
    )


def door(colour: str, bearing: float = 0.0, width: float = 0.2) -> DoorSighting:
    """A door sighting; ``bearing`` in radians (+ = left), ``width`` a fraction of the image."""
    return DoorSighting(colour=colour, bearing=bearing, width=width, height=width)
