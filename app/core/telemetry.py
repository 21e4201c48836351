"""Live robot telemetry: what a worker publishes about its robot while it runs.

One :class:`RobotTelemetry` record is what the live feed sends as a ``robot`` event
(its :meth:`~RobotTelemetry.to_json` is the event's data, the wire format the
dashboard reads) and what ``GET /api/robots`` prefers to the robot's stored row while
the worker is alive in the same process.  Poses and rooms are ground truth, for
display only; ``believed_room`` is what the robot itself believes.

Pure: plain values, no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from app.core.robot_state import RobotStatus


@dataclass(frozen=True, slots=True)
class TelemetryPose:
    """A robot's pose for display: position (mm, 0.1 mm) and heading (radians, 1e-4)."""

    x: float
    y: float
    heading: float


@dataclass(frozen=True, slots=True)
class ObjectMark:
    """An object on the map: where it is (mm) and whether a gripper holds it."""

    x: float
    y: float
    held: bool


@dataclass(frozen=True, slots=True)
class RobotTelemetry:
    """One robot's live state (see the module docstring).

    ``module`` / ``behaviour`` / ``reason`` are what acted in the last step (``None``
    while parked or paused); ``activations`` are that module's behaviour activations
    and ``threshold`` its θ; ``carrying`` the delivery whose object the gripper holds;
    ``delivery_id`` the delivery the robot works on; ``step`` the office's step count;
    ``at`` when the record was made (the planner's clock).
    """

    robot_id: str
    status: RobotStatus
    step: int
    at: datetime
    pose: TelemetryPose | None = None
    believed_room: str | None = None
    true_room: str | None = None
    module: str | None = None
    behaviour: str | None = None
    reason: str | None = None
    carrying: int | None = None
    delivery_id: int | None = None
    activations: Mapping[str, float] = field(default_factory=dict)
    threshold: float | None = None
    objects: tuple[ObjectMark, ...] = ()
    doors: Mapping[str, bool] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The record as the live feed sends it (JSON-serialisable)."""
        pose = self.pose
        return {
            "robot_id": self.robot_id,
            "status": str(self.status),
            "pose": None if pose is None else {"x": pose.x, "y": pose.y, "heading": pose.heading},
            "believed_room": self.believed_room,
            "true_room": self.true_room,
            "module": self.module,
            "behaviour": self.behaviour,
            "reason": self.reason,
            "carrying": self.carrying,
            "delivery_id": self.delivery_id,
            "step": self.step,
            "activations": dict(self.activations),
            "threshold": self.threshold,
            "objects": [{"x": o.x, "y": o.y, "held": o.held} for o in self.objects],
            "doors": dict(self.doors),
            "at": self.at.isoformat(),
        }

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RobotTelemetry:
        """A record from :meth:`to_json`'s dict (e.g. the live feed's last robot event)."""
        pose = data.get("pose")
        return cls(
            robot_id=str(data["robot_id"]),
            status=RobotStatus(data["status"]),
            step=int(data["step"]),
            at=datetime.fromisoformat(str(data["at"])),
            pose=None
            if not pose
            else TelemetryPose(float(pose["x"]), float(pose["y"]), float(pose["heading"])),
            believed_room=data.get("believed_room"),
            true_room=data.get("true_room"),
            module=data.get("module"),
            behaviour=data.get("behaviour"),
            reason=data.get("reason"),
            carrying=data.get("carrying"),
            delivery_id=data.get("delivery_id"),
            activations={str(k): float(v) for k, v in (data.get("activations") or {}).items()},
            threshold=data.get("threshold"),
            objects=tuple(
                ObjectMark(float(o["x"]), float(o["y"]), bool(o["held"]))
                for o in data.get("objects") or ()
            ),
            doors={str(k): bool(v) for k, v in (data.get("doors") or {}).items()},
        )
