"""The queue's domain vocabulary: statuses, feedback, plans, queue items and events.

Pure: no database, no framework, no clock.  The tables in ``app.db`` store these
values; the service and its repository port exchange them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from enum import StrEnum
from typing import Any

from app.core.roles import Role


class DeliveryStatus(StrEnum):
    """Where a task is in its life."""

    QUEUED = "queued"
    """Planned and waiting to be dispatched."""
    WAITING = "waiting"
    """Held by its user's Wait feedback; not dispatched until Critical, Minor or the timeout."""
    NEEDS_INPUT = "needs_input"
    """No library entry for its command; its user must supply a module sequence."""
    ACTIVE = "active"
    """Claimed by a robot, which is working on it."""
    DONE = "done"
    """Delivered (terminal)."""
    FAILED = "failed"
    """Given up after bounded retries, with a reason (terminal)."""
    CANCELLED = "cancelled"
    """Cancelled by its user or an operator (terminal)."""

    @property
    def is_terminal(self) -> bool:
        """True for done, failed and cancelled: these never change again."""
        return self in TERMINAL_STATUSES


TERMINAL_STATUSES = frozenset(
    {DeliveryStatus.DONE, DeliveryStatus.FAILED, DeliveryStatus.CANCELLED}
)
OPEN_STATUSES = frozenset(set(DeliveryStatus) - TERMINAL_STATUSES)


class FeedbackKind(StrEnum):
    """The paper's feedback set X."""

    WAIT = "wait"
    """Hold the task: not dispatched; an active one pauses at a safe point."""
    CRITICAL = "critical"
    """Raise the task above all normal work (and release a hold)."""
    MINOR = "minor"
    """Lower the task (and release a hold)."""


class EventKind(StrEnum):
    """What a delivery event records (``DeliveryEventRow.kind``; docs/PLANNER.md lists data)."""

    SUBMITTED = "submitted"
    """The task entered the queue; data has its priority components."""
    NEEDS_INPUT = "needs_input"
    """No library entry for the command: its user is asked for the module sequence."""
    PLANNED = "planned"
    """The command was expanded with a library version into subtasks and modules."""
    LIBRARY_UPDATED = "library_updated"
    """A new library version was stored (by an operator, or from a user's sequence)."""
    FEEDBACK = "feedback"
    """The user sent Wait, Critical or Minor."""
    PRIORITY_CHANGED = "priority_changed"
    """A discrete cause changed P' (feedback, hold released, claim); old and new components."""
    HELD = "held"
    """Wait holds the task until ``hold_until``."""
    HOLD_RELEASED = "hold_released"
    """The hold ended: Critical, Minor or the timeout."""
    CLAIMED = "claimed"
    """A robot took the task (lease token, position and components at the time)."""
    TAKEN_OVER = "taken_over"
    """A robot took the task after its previous robot's lease expired."""
    MODULES_SKIPPED = "modules_skipped"
    """The robot already was where the first modules of a subtask lead, so they were skipped."""
    MODULE_DONE = "module_done"
    """A module reached its goal (steps taken)."""
    CHECKPOINT = "checkpoint"
    """A subtask finished: the task resumes after it from now on."""
    RETRY = "retry"
    """A module got stuck; it is tried again (attempt n of max)."""
    SWITCHED_OUT = "switched_out"
    """Eq (5): the robot left this task for another one found where it is (why: slack)."""
    SWITCHED_IN = "switched_in"
    """Eq (5): the robot took this task's next subtask because it was at its position."""
    SWITCH_DECLINED = "switch_declined"
    """Eq (5): a task was found at the robot's position but not taken (why: slack, gripper)."""
    RESUMED = "resumed"
    """The robot came back to this task, from its checkpoint."""
    PAUSED = "paused"
    """Wait on an active task: the robot stops at its next safe point."""
    DOOR_CHANGED = "door_changed"
    """A door the robot saw opened or closed while it worked on this task."""
    LATE = "late"
    """The deadline passed before the task was done (it is still delivered)."""
    DONE = "done"
    """Delivered."""
    FAILED = "failed"
    """Given up, with a reason."""
    CANCELLED = "cancelled"
    """Cancelled by its user or an operator."""
    RELEASED = "released"
    """A robot gave the task back to the queue (shutdown); the checkpoint is kept."""
    STALLED = "stalled"
    """The robot has waited at a closed door longer than ``ERRAND_STALL_NOTICE_S`` (room,
    since, waited_s); once per wait."""


# ---------------------------------------------------------------------------------------
# Who acts


@dataclass(frozen=True, slots=True)
class Actor:
    """The user behind a request: members act on their own deliveries, operators on any."""

    user_id: int
    role: Role

    @property
    def is_operator(self) -> bool:
        """True when the actor may act on every delivery, the library and the world."""
        return self.role is Role.OPERATOR

    def may_act_on(self, owner_id: int) -> bool:
        """True when this actor may see and change a delivery owned by ``owner_id``."""
        return self.is_operator or self.user_id == owner_id


# ---------------------------------------------------------------------------------------
# Plans: the library's expansion of a command


@dataclass(frozen=True, slots=True)
class ModuleCall:
    """One behaviour-network module with its parameters (placeholders resolved in a plan)."""

    module: str
    params: Mapping[str, str] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The stored form: ``{"module": …, "params": {…}}``."""
        return {"module": self.module, "params": dict(self.params)}


@dataclass(frozen=True, slots=True)
class Subtask:
    """A named run of modules; finishing it moves the task's checkpoint."""

    name: str
    modules: tuple[ModuleCall, ...]

    def to_json(self) -> dict[str, Any]:
        """The stored form: ``{"name": …, "modules": […]}``."""
        return {"name": self.name, "modules": [m.to_json() for m in self.modules]}


@dataclass(frozen=True, slots=True)
class Plan:
    """A task's module sequence d_1…d_k, grouped in subtasks (the queue item's ``sequence``)."""

    command: str
    version: int
    subtasks: tuple[Subtask, ...]

    def to_json(self) -> dict[str, Any]:
        """The stored form (``DeliveryRow.sequence``)."""
        return {
            "command": self.command,
            "version": self.version,
            "subtasks": [s.to_json() for s in self.subtasks],
        }

    @staticmethod
    def from_json(data: Mapping[str, Any]) -> Plan:
        """Inverse of :meth:`to_json` (for stored, already validated plans)."""
        return Plan(
            command=str(data["command"]),
            version=int(data["version"]),
            subtasks=tuple(
                Subtask(
                    name=str(s["name"]),
                    modules=tuple(
                        ModuleCall(
                            str(m["module"]), {str(k): str(v) for k, v in m["params"].items()}
                        )
                        for m in s["modules"]
                    ),
                )
                for s in data["subtasks"]
            ),
        )


# ---------------------------------------------------------------------------------------
# The queue item and what is stored next to it


@dataclass(slots=True)
class Delivery:
    """A queue item q_i: the user's fields and the planner's management fields.

    ``checkpoint`` is the index of the last finished subtask (-1: none yet);
    ``module_index`` is the module of subtask ``checkpoint + 1`` the robot is at.
    ``next_room`` is Pos_j of Eq (5): the room the next subtask goes to (None when it
    goes nowhere, or before planning).  ``suspended`` marks a task a robot holds but
    left for another by Eq (5); it resumes from its checkpoint.  ``lease_token`` is
    the fencing token, incremented at every claim.  ``id`` is 0 until stored.
    """

    id: int
    user_id: int
    command: str
    from_room: str | None
    to_room: str
    deadline: datetime
    note: str | None
    created_at: datetime
    status: DeliveryStatus
    updated_at: datetime
    priority: float = 0.0
    feedback: FeedbackKind | None = None
    feedback_at: datetime | None = None
    hold_until: datetime | None = None
    checkpoint: int = -1
    module_index: int = 0
    sequence: Plan | None = None
    library_version: int | None = None
    next_room: str | None = None
    late: bool = False
    attempts: int = 0
    failure_reason: str | None = None
    finished_at: datetime | None = None
    robot_id: str | None = None
    lease_token: int = 0
    lease_expires_at: datetime | None = None
    suspended: bool = False


@dataclass(frozen=True, slots=True)
class QueueEntry:
    """The few fields of an open task that ordering needs (loaded for every open task)."""

    id: int
    user_id: int
    command: str
    from_room: str | None
    to_room: str
    deadline: datetime
    status: DeliveryStatus
    feedback: FeedbackKind | None
    hold_until: datetime | None
    robot_id: str | None
    lease_expires_at: datetime | None
    checkpoint: int
    late: bool


@dataclass(frozen=True, slots=True)
class NewEvent:
    """An event to append; ``delivery_id`` None for robot- or world-level events."""

    delivery_id: int | None
    kind: EventKind
    at: datetime
    data: Mapping[str, Any] = field(default_factory=dict)
    robot_id: str | None = None
    actor_id: int | None = None


@dataclass(frozen=True, slots=True)
class EventRecord:
    """A stored event; ``id`` orders all events (and is the SSE event id)."""

    id: int
    delivery_id: int | None
    kind: str
    at: datetime
    data: Mapping[str, Any]
    robot_id: str | None
    actor_id: int | None


@dataclass(frozen=True, slots=True)
class LibraryEntry:
    """One stored version of a command's library definition (raw JSON form)."""

    command: str
    version: int
    definition: Mapping[str, Any]
    created_at: datetime
    created_by: int | None
    reason: str | None


@dataclass(frozen=True, slots=True)
class TravelStat:
    """A learned cost: the running mean of ``samples`` observations, in steps."""

    mean_steps: float
    samples: int
