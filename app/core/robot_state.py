"""A robot's reported state: what its worker writes and the API shows."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from enum import StrEnum


class RobotStatus(StrEnum):
    """What a robot is doing, as its worker reports it and the API shows it."""

    STARTING = "starting"
    """The worker is loading the robot's world and has not asked for work yet."""
    PARKED = "parked"
    """No work: the robot stands still until the planner has something for it."""
    WORKING = "working"
    """Running a module of a delivery."""
    PAUSED = "paused"
    """Holding still because its delivery's user sent Wait."""
    WAITING_AT_DOOR = "waiting_at_door"
    """In front of its target room's closed door, waiting for it to open."""
    DOORWAY_WAIT = "doorway_wait"
    """Waiting for another robot to clear a doorway (door reservations): the door is open,
    nobody is told of a stall and the delivery is never set aside for it."""
    OFFLINE = "offline"
    """Its worker has not reported for a while (decided by readers, never written)."""


@dataclass(frozen=True, slots=True)
class RobotState:
    """A robot as its worker reports it.

    ``believed_room`` is what the robot believes from the door colours it passed;
    ``true_room`` and the pose (mm, radians) are ground truth, for display only.
    ``carrying`` is the delivery whose object the gripper holds.
    """

    id: str
    status: RobotStatus | str
    step: int
    believed_room: str | None = None
    true_room: str | None = None
    x: float | None = None
    y: float | None = None
    heading: float | None = None
    module: str | None = None
    behaviour: str | None = None
    carrying: int | None = None
    updated_at: datetime | None = None
