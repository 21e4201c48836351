"""What the queue service hands to its callers, and what robots report to it.

Plain frozen values: the API turns views into JSON, the robot worker runs assignments
and sends check events.  Pure.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from enum import StrEnum

from app.scheduler.adjustment import SwitchDecision
from app.scheduler.history import lateness_s
from app.scheduler.model import Delivery, DeliveryStatus, EventRecord, QueueEntry
from app.scheduler.priority import DispatchClass, PriorityComponents

# ---------------------------------------------------------------------------------------
# Requests


@dataclass(frozen=True, slots=True)
class SubmitRequest:
    """A new delivery as its user asks for it (``deadline`` tz-aware)."""

    from_room: str | None
    to_room: str
    deadline: datetime
    command: str = "deliver"
    note: str | None = None


# ---------------------------------------------------------------------------------------
# Views for people


class ModuleState(StrEnum):
    """Where a module of a task's sequence stands."""

    DONE = "done"
    """Finished (or skipped because the robot already was there)."""
    CURRENT = "current"
    """The module the task is at."""
    PENDING = "pending"
    """Still to come."""


@dataclass(frozen=True, slots=True)
class ModuleView:
    """One module of the sequence with its parameters and state."""

    module: str
    params: Mapping[str, str]
    state: ModuleState


@dataclass(frozen=True, slots=True)
class SubtaskView:
    """One subtask; ``done`` when it is at or before the checkpoint."""

    index: int
    name: str
    done: bool
    modules: tuple[ModuleView, ...]


@dataclass(frozen=True, slots=True)
class DeliveryView:
    """A delivery as its owner (or an operator) sees it.

    ``delivery`` is a copy of the stored task, taken when the view was made (the
    service's own object goes on changing; this one is never changed): its fields are
    the task's own, read as ``view.delivery.order.to_room``.  The view adds only what it
    derives from them and from the rest of the queue; where a name is in both
    (``late``, ``sequence``, ``priority``, ``eta_*``), the view's is the one to show:

    ``late`` is true once the deadline has passed before completion, even before the
    task records it.  ``priority``, ``position`` (1-based, in the whole open queue) and
    ``dispatch`` are None once the delivery is finished.  ``events`` is the history
    (only in detail views).
    """

    delivery: Delivery
    late: bool
    sequence: tuple[SubtaskView, ...]
    priority: PriorityComponents | None
    position: int | None
    dispatch: DispatchClass | None
    events: tuple[EventRecord, ...] = ()
    eta_pickup_at: datetime | None = None
    """When the optimiser's plan expects its parcel picked up (None: unknown, or done)."""
    eta_delivered_at: datetime | None = None
    """When the optimiser's plan expects it delivered (None: unknown)."""
    picked_up_at: datetime | None = None
    """When the robot finished the first subtask of a delivery with a departure room
    (it holds the object from then on); None before that, and for ``go``."""

    @property
    def id(self) -> int:
        """The delivery's id (the key every caller looks a view up by)."""
        return self.delivery.id

    @property
    def status(self) -> DeliveryStatus:
        """The delivery's status."""
        return self.delivery.status

    @property
    def delivered_at(self) -> datetime | None:
        """When it was delivered (``finished_at`` of a done task), else None."""
        d = self.delivery
        return d.finished_at if d.status is DeliveryStatus.DONE else None

    @property
    def lateness_s(self) -> float | None:
        """Seconds after the deadline it arrived (negative: early); None if not delivered."""
        return lateness_s(self.delivery.order.deadline, self.delivered_at)


@dataclass(frozen=True, slots=True)
class QueueItem:
    """One open delivery in dispatch order.

    ``entry`` is the open task as ordering loads it (it holds no note: the queue is
    public); the item adds its 1-based ``position``, ``late`` (the deadline has passed,
    recorded or not), its ``dispatch`` class and its ``priority`` components.
    """

    position: int
    entry: QueueEntry
    late: bool
    dispatch: DispatchClass
    priority: PriorityComponents

    @property
    def delivery_id(self) -> int:
        """The delivery's id."""
        return self.entry.id


# ---------------------------------------------------------------------------------------
# The robot's side


RETRY = "retry"
"""The :attr:`Assignment.reason` of a module given again after it reported STUCK."""


@dataclass(frozen=True, slots=True)
class Assignment:
    """The module a robot must run now, under a lease.

    The worker runs ``module`` with ``params`` (rooms resolved) and reports check events
    quoting ``delivery_id``, ``lease_token``, ``subtask_index`` and ``module_index``.
    ``paused``: Wait holds the task — stop at a safe point and poll ``heartbeat``.
    ``carrying``: this task's object is in the gripper.  ``reason`` says how the robot
    came to it: ``claimed``, ``taken_over``, ``reclaimed`` (after a restart),
    ``continued``, ``retry``, ``switched`` (Eq 5) or ``resumed``.
    """

    delivery_id: int
    robot_id: str
    lease_token: int
    lease_expires_at: datetime
    subtask_index: int
    subtask_name: str
    module_index: int
    module: str
    params: Mapping[str, str]
    paused: bool
    carrying: bool
    reason: str
    from_room: str | None
    to_room: str
    deadline: datetime

    def same_module(self, other: Assignment | None) -> bool:
        """True when ``other`` asks for the very module this one does."""
        return other is not None and (
            other.delivery_id,
            other.subtask_index,
            other.module_index,
        ) == (self.delivery_id, self.subtask_index, self.module_index)

    def continues(self, running: Assignment | None) -> bool:
        """Whether the robot keeps running the module of ``running`` (with this lease).

        True for the same module, except a :data:`RETRY`: a module that reported STUCK
        starts afresh, with its whole stuck limit.
        """
        return self.reason != RETRY and self.same_module(running)


@dataclass(frozen=True, slots=True)
class Directive:
    """The planner's answer to a check event.

    ``assignment`` is what to run now (it may be the module already running: compare
    with :meth:`Assignment.continues`, and always adopt the new ``lease_token``);
    None means the robot holds nothing and the queue has nothing for it: park.
    ``decision`` is the Eq (5) evaluation (None when it was not evaluated);
    ``finished`` lists deliveries that reached done or failed during this call.
    """

    assignment: Assignment | None
    decision: SwitchDecision | None = None
    finished: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class LeaseStatus:
    """A renewed lease: until when, and whether Wait holds the task (stay paused)."""

    delivery_id: int
    lease_token: int
    lease_expires_at: datetime
    paused: bool
    status: DeliveryStatus


@dataclass(frozen=True, slots=True)
class ModuleSucceeded:
    """The module reached its goal after ``steps`` control steps.

    ``started_in`` is the room the robot believed it was in when the module started
    (learned costs are keyed by it), ``robot_room`` where it believes it is now.
    """

    subtask_index: int
    module_index: int
    steps: int
    started_in: str | None
    robot_room: str | None


@dataclass(frozen=True, slots=True)
class ModuleStuck:
    """The module made no progress for its stuck limit; ``reason`` in words."""

    subtask_index: int
    module_index: int
    reason: str
    robot_room: str | None
    steps: int = 0


@dataclass(frozen=True, slots=True)
class RoomRecognised:
    """The robot recognised the room it is in (it passed that room's door)."""

    robot_room: str


@dataclass(frozen=True, slots=True)
class DoorChanged:
    """The robot saw a door open or close."""

    room: str
    open: bool
    robot_room: str | None = field(default=None)


@dataclass(frozen=True, slots=True)
class DoorBlocked:
    """The robot, carrying nothing, has waited at ``room``'s closed door since ``since``
    for the door wait time: the delivery is set aside until that door opens."""

    room: str
    since: datetime
    robot_room: str | None = field(default=None)


CheckEvent = ModuleSucceeded | ModuleStuck | RoomRecognised | DoorChanged | DoorBlocked
"""A check event: the moments the planner re-evaluates Eq (5)."""
