"""A robot's reported state: what its worker writes and the API shows."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime


@dataclass(frozen=True, slots=True)
class RobotState:
    """A robot as its worker reports it.

    ``believed_room`` is what the robot believes from the door colours it passed;
    ``true_room`` and the pose (mm, radians) are ground truth, for display only.
    ``carrying`` is the delivery whose object the gripper holds.
    """

    id: str
    status: str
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
