"""The wait at a shared doorway, one behaviour for every module that passes a door.

With door reservations (a fleet), a module that wants to pass a doorway asks for it and
senses the answer as ``door_granted`` / ``door_not_granted``.  Until it is granted the
robot waits clear of the doorway's approach: it backs off while the door it looks at is
near (wide in the image) and nothing is close behind it, else it stands still.  The
behaviour network selects this WAIT by Eq (1)–(2) like any other behaviour.

Pure: reads only the percept.
"""

from __future__ import annotations

from collections.abc import Callable

from app.behaviour.definition import Behaviour, BehaviourRole
from app.behaviour.sensing import wheels
from app.core.percept import DoorSighting, MotorCommand, Percept


def doorway_wait(
    name: str,
    sight: Callable[[Percept], DoorSighting | None],
    *,
    back_off_width: float,
    back_clear_level: float,
    back_off_speed: float,
    shared_doors: bool,
) -> tuple[Behaviour, ...]:
    """The WAIT behaviour ``name`` (none without shared doors): back off from the door
    ``sight`` finds while it is at least ``back_off_width`` of the image wide and the
    rear IR sensors read below ``back_clear_level``; otherwise stop."""
    if not shared_doors:
        return ()

    def wait(percept: Percept) -> MotorCommand:
        door = sight(percept)
        behind = max(percept.ir[6], percept.ir[7])
        if door is not None and door.width >= back_off_width and behind < back_clear_level:
            return wheels(-back_off_speed, 0.0)
        return MotorCommand.stop()

    return (
        Behaviour(
            name,
            ("door_not_granted",),
            ("door_granted",),
            (),
            wait,
            role=BehaviourRole.WAIT,
        ),
    )
