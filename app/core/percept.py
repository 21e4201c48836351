"""The contract between the robot's sensors and the behaviour networks.

Both ``app.robot`` (which produces percepts and consumes motor commands) and
``app.behaviour`` (which maps percepts to motor commands) import these types, and
neither imports the other's internals.  Everything here is a plain value: no
physics, no clock, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

IR_SENSOR_COUNT = 8
"""Khepera II has eight infrared proximity sensors (and eight light sensors at the same places)."""

IR_MAX = 1023.0
"""The largest IR or light reading; 0 is the smallest."""

BLACK = "black"
"""The colour vision reports for a closed door."""


class GripperAction(StrEnum):
    """What a motor command asks of the gripper this step."""

    NONE = "none"
    """Leave the gripper as it is."""
    GRIP = "grip"
    """Close on the object in reach (fails, harmlessly, when none is in reach)."""
    RELEASE = "release"
    """Open and put the held object down in front of the robot."""


@dataclass(frozen=True, slots=True)
class DoorSighting:
    """One door recognised in the camera image.

    ``colour`` is the recognised colour name (``"red"``, ``"green"``, ``"blue"``,
    ``"yellow"`` by default) or ``"black"`` for a closed door.  ``bearing`` is in
    radians, 0 straight ahead, positive to the left (counter-clockwise), within the
    camera's field of view.  ``width`` and ``height`` are the blob's apparent size as
    fractions (0..1) of the image width and height; both grow as the robot nears.
    """

    colour: str
    bearing: float
    width: float
    height: float


@dataclass(frozen=True, slots=True)
class Percept:
    """Everything the reactive level may know in one control cycle.

    ``ir`` and ``light`` hold eight values each in Khepera II sensor order
    (0 left, 1 front-left 45°, 2 front-left, 3 front-right, 4 front-right 45°,
    5 right, 6 back-right, 7 back-left), each 0..1023.  IR: higher = closer.
    Light: higher = brighter (the simulator reports intensity, not the Khepera's
    inverted raw value).  ``doors`` are the camera's door detections, nearest
    (largest) first.  ``believed_room`` is the room the robot believes it is in from
    the door colours it has passed (``None`` when it does not know); it is never
    taken from ground truth.  ``odometry`` is the robot's dead reckoning from its own
    wheel speeds: ``(x, y, heading)`` in mm and radians, in a frame of its own that
    starts at ``(0, 0, 0)`` where the robot was switched on; it drifts, and it says
    nothing about where the office is.  ``door_granted`` is the office's answer to the
    robot's last :attr:`MotorCommand.door_request` (a traffic light at the doorways, not
    a pose): ``True`` when the robot may pass (it holds the doorway it asked for, or it
    asked for none), ``False`` while another robot holds it, ``None`` in an office that
    keeps no door reservations (a solo robot: always free to pass).
    """

    ir: tuple[float, ...]
    light: tuple[float, ...]
    doors: tuple[DoorSighting, ...] = ()
    holding: bool = False
    object_in_reach: bool = False
    believed_room: str | None = None
    odometry: tuple[float, float, float] = (0.0, 0.0, 0.0)
    door_granted: bool | None = None


@dataclass(frozen=True, slots=True)
class MotorCommand:
    """What the behaviour chose for this step.

    ``left`` and ``right`` are wheel speeds as fractions of the robot's top wheel
    speed, in [-1, 1]; the robot clips anything outside.  Positive drives forward.
    ``door_request`` names the room whose doorway the robot wants to pass (``None``:
    none); the answer comes back as :attr:`Percept.door_granted`.
    """

    left: float
    right: float
    gripper: GripperAction = field(default=GripperAction.NONE)
    door_request: str | None = None

    @staticmethod
    def stop() -> MotorCommand:
        """Both wheels still, gripper untouched."""
        return MotorCommand(0.0, 0.0)
