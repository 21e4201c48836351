"""The queue's domain vocabulary: statuses, feedback, plans, queue items and events.

Pure: no database, no framework, no clock.  The tables in ``app.db`` store these
values; the service and its repository port exchange them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from enum import StrEnum
from typing import Any

from app.core.modules import CATALOGUE, ModuleName
from app.core.roles import Role
from app.scheduler.errors import BrokenInvariant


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
    AT_RISK = "at_risk"
    """The optimiser's plan puts the delivery past its deadline (eta, deadline, late_by_s);
    once until it is back on time."""
    BACK_ON_TIME = "back_on_time"
    """The plan, after an ``at_risk``, delivers it by its deadline again (eta, deadline)."""
    SET_ASIDE = "set_aside"
    """An empty-handed robot waited ``ERRAND_DOOR_WAIT_S`` at a closed door and gave the
    delivery back to the queue until that door opens (room, since, waited_s)."""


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


GRIP_DELTA: Mapping[str, int] = {
    name.value: entry.grip_delta for name, entry in CATALOGUE.items() if entry.grip_delta
}
"""How a module changes the number of objects the robot holds (from the catalogue)."""

# ---------------------------------------------------------------------------------------
# Reading a plan at a checkpoint


def is_finished(plan: Plan, checkpoint: int) -> bool:
    """True once the last subtask is the checkpoint."""
    return checkpoint >= len(plan.subtasks) - 1


def next_subtask(plan: Plan, checkpoint: int) -> Subtask | None:
    """The subtask after the checkpoint (None when the plan is finished)."""
    index = checkpoint + 1
    return plan.subtasks[index] if index < len(plan.subtasks) else None


def subtask_room(subtask: Subtask) -> str | None:
    """Where a subtask does its work: the room of its first ``go_to_room`` (None if none)."""
    for call in subtask.modules:
        room = call.params.get("room")
        if room is not None:
            return room
    return None


def next_room(plan: Plan | None, checkpoint: int) -> str | None:
    """Pos_j of Eq (5): the room of the task's next subtask (None: finished or unplanned)."""
    if plan is None:
        return None
    subtask = next_subtask(plan, checkpoint)
    return None if subtask is None else subtask_room(subtask)


def load_after(plan: Plan, checkpoint: int, module_index: int = 0) -> int:
    """Objects this task has in the gripper after ``checkpoint`` and ``module_index``
    modules of the next subtask (0 or 1 for a valid plan)."""
    load = 0
    for s_index, subtask in enumerate(plan.subtasks):
        if s_index <= checkpoint:
            load += sum(GRIP_DELTA.get(m.module, 0) for m in subtask.modules)
        elif s_index == checkpoint + 1:
            load += sum(GRIP_DELTA.get(m.module, 0) for m in subtask.modules[:module_index])
    return load


def peak_load(subtask: Subtask) -> int:
    """The most objects a subtask adds to the gripper at any moment (0 if it picks none)."""
    running = peak = 0
    for call in subtask.modules:
        running += GRIP_DELTA.get(call.module, 0)
        peak = max(peak, running)
    return peak


def fits_gripper(subtask: Subtask, robot_load: int, capacity: int) -> bool:
    """True when the robot, holding ``robot_load`` objects, can run ``subtask``."""
    return robot_load + peak_load(subtask) <= capacity


def safe_checkpoint(plan: Plan, checkpoint: int) -> int:
    """The latest checkpoint ≤ ``checkpoint`` at which this task holds nothing.

    A robot that takes over another's task cannot have that robot's object in its
    gripper, so the task goes back to before its pick-up.
    """
    for candidate in range(checkpoint, -2, -1):
        if load_after(plan, candidate) == 0:
            return candidate
    return -1


def skip_count(subtask: Subtask, robot_room: str | None) -> int:
    """How many leading modules of a subtask the robot can skip where it is.

    When the subtask's first ``go_to_room`` leads to the room the robot is in, and only
    ``navigate`` comes before it, those modules would take the robot out of the room
    and back: they are skipped.  Otherwise 0.
    """
    if robot_room is None:
        return 0
    for index, call in enumerate(subtask.modules):
        if call.module == ModuleName.GO_TO_ROOM:
            return index + 1 if call.params.get("room") == robot_room else 0
        if call.module != ModuleName.NAVIGATE:
            return 0
    return 0


# ---------------------------------------------------------------------------------------
# The queue item and what is stored next to it


def unplanned(d: Delivery) -> BrokenInvariant:
    """The error for a task used as planned that has no plan."""
    return BrokenInvariant(f"delivery {d.id} ({d.status}) has no plan")


@dataclass(frozen=True, slots=True)
class HoldLimits:
    """How long Wait holds a task (``ERRAND_PLANNER_…``; see docs/PLANNER.md).

    * a task no robot carries (queued, or claimed but its parcel not yet picked up)
      waits ``queued``, off the robot: a claimed one goes back to the queue as waiting
      and its robot is free for other work at once;
    * a task whose parcel a robot carries holds that robot at most ``carried``, then
      the robot goes on with it;
    * Wait again during a hold restarts that time, but never past ``longest`` after the
      Wait that began the hold.
    """

    queued: timedelta
    carried: timedelta
    longest: timedelta


@dataclass(frozen=True, slots=True)
class Order:
    """What its user asked for: fixed at submission, never changed after.

    ``user_id`` is the owner; ``command`` names the library entry whose module sequence
    does the work; ``from_room`` is where the object is picked up (None for a command
    that goes to one room); ``to_room`` where it goes; ``deadline`` is tz-aware.
    """

    user_id: int
    command: str
    from_room: str | None
    to_room: str
    deadline: datetime


@dataclass(slots=True)
class Delivery:
    """A queue item q_i: the user's :class:`Order` and the planner's management fields.

    ``checkpoint`` is the index of the last finished subtask (-1: none yet);
    ``module_index`` is the module of subtask ``checkpoint + 1`` the robot is at.
    ``next_room`` is Pos_j of Eq (5): the room the next subtask goes to (None when it
    goes nowhere, or before planning).  ``suspended`` marks a task a robot holds but
    left for another by Eq (5); it resumes from its checkpoint.  ``lease_token`` is
    the fencing token, incremented at every claim.  ``id`` is 0 until stored.
    """

    id: int
    order: Order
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
    hold_started_at: datetime | None = None
    eta_pickup_at: datetime | None = None
    eta_delivered_at: datetime | None = None

    # -----------------------------------------------------------------------------------
    # Transitions: each changes the delivery and returns the events that record it, in
    # the order they are appended.  ``now`` is always the caller's clock reading.

    def current_call(self) -> ModuleCall:
        """The module the task is at (it must be planned and not finished)."""
        if self.sequence is None:
            raise unplanned(self)
        return self.sequence.subtasks[self.checkpoint + 1].modules[self.module_index]

    def mark_late(self, now: datetime) -> list[NewEvent]:
        """Record, once, that the deadline passed before the task was done."""
        if self.late or now <= self.order.deadline:
            return []
        self.late = True
        overdue = (now - self.order.deadline).total_seconds()
        return [
            NewEvent(
                self.id,
                EventKind.LATE,
                now,
                {"deadline": self.order.deadline.isoformat(), "overdue_s": round(overdue, 3)},
                robot_id=self.robot_id,
            )
        ]

    def _close(self, status: DeliveryStatus, now: datetime) -> None:
        self.status = status
        self.finished_at = now
        self.lease_expires_at = None
        self.suspended = False
        self.next_room = None
        self.updated_at = now

    def finish(
        self, status: DeliveryStatus, now: datetime, *, reason: str | None = None
    ) -> list[NewEvent]:
        """End the task as done or failed (with ``reason``); late first if it is."""
        events = self.mark_late(now)
        self._close(status, now)
        self.failure_reason = reason
        kind = EventKind.DONE if status is DeliveryStatus.DONE else EventKind.FAILED
        events.append(
            NewEvent(
                self.id,
                kind,
                now,
                {"late": self.late, "reason": reason, "robot_id": self.robot_id},
                robot_id=self.robot_id,
            )
        )
        return events

    def cancel(self, now: datetime, actor_id: int) -> list[NewEvent]:
        """Cancel the open task (its robot loses the lease at its next report)."""
        was = self.status
        self._close(DeliveryStatus.CANCELLED, now)
        return [
            NewEvent(
                self.id,
                EventKind.CANCELLED,
                now,
                {"was": was.value, "robot_id": self.robot_id},
                actor_id=actor_id,
            )
        ]

    def carrying(self) -> bool:
        """True when a robot holds this task with its parcel in the gripper."""
        return (
            self.robot_id is not None
            and self.sequence is not None
            and not self.status.is_terminal
            and load_after(self.sequence, self.checkpoint, self.module_index) > 0
        )

    def _unassign(self, now: datetime) -> None:
        """Back to the queue without a robot, before a pick-up it would take away."""
        if self.sequence is not None:
            self.checkpoint = safe_checkpoint(self.sequence, self.checkpoint)
        self.module_index = 0
        self.next_room = next_room(self.sequence, self.checkpoint)
        self.robot_id = None
        self.lease_expires_at = None
        self.suspended = False
        if self.status is not DeliveryStatus.WAITING:
            self.status = DeliveryStatus.QUEUED
        self.updated_at = now

    def _released(self, now: datetime, robot_id: str | None, **why: Any) -> NewEvent:
        return NewEvent(
            self.id,
            EventKind.RELEASED,
            now,
            {"checkpoint": self.checkpoint, **why},
            robot_id=robot_id,
        )

    def set_aside(self, now: datetime, robot_id: str, room: str, since: datetime) -> list[NewEvent]:
        """Back to the queue: the robot, carrying nothing, waited at ``room``'s closed
        door since ``since`` for the door wait time (``ERRAND_DOOR_WAIT_S``)."""
        self._unassign(now)
        data = {
            "room": room,
            "since": since.isoformat(),
            "waited_s": round((now - since).total_seconds(), 3),
            "checkpoint": self.checkpoint,
        }
        return [NewEvent(self.id, EventKind.SET_ASIDE, now, data, robot_id=robot_id)]

    def release(self, now: datetime, robot_id: str) -> list[NewEvent]:
        """Give the task back to the queue, before a pick-up the robot would take away."""
        self._unassign(now)
        return [self._released(now, robot_id)]

    def give_feedback(
        self,
        kind: FeedbackKind,
        now: datetime,
        *,
        note: str | None,
        actor_id: int,
        hold: HoldLimits,
    ) -> list[NewEvent]:
        """Apply Wait, Critical or Minor (the last feedback counts).

        Wait holds the task; what that does to its robot is :class:`HoldLimits`'
        rule.  Critical and Minor release a hold (and set f of Eq 4).
        """
        events = [
            NewEvent(
                self.id,
                EventKind.FEEDBACK,
                now,
                {"kind": kind.value, "note": note},
                actor_id=actor_id,
            )
        ]
        self.feedback = kind
        self.feedback_at = now
        if kind is FeedbackKind.WAIT:
            events.extend(self._hold(now, hold, actor_id))
        else:
            if self.hold_until is not None:
                events.append(
                    NewEvent(
                        self.id,
                        EventKind.HOLD_RELEASED,
                        now,
                        {"reason": kind.value},
                        actor_id=actor_id,
                    )
                )
            self.hold_until = None
            self.hold_started_at = None
            if self.status is DeliveryStatus.WAITING:
                self.status = DeliveryStatus.ACTIVE if self.robot_id else DeliveryStatus.QUEUED
        self.updated_at = now
        return events

    def _hold(self, now: datetime, limits: HoldLimits, actor_id: int) -> list[NewEvent]:
        started = now
        if self.hold_until is not None and now < self.hold_until and self.hold_started_at:
            started = self.hold_started_at
        carried = self.carrying()
        duration = limits.carried if carried else limits.queued
        self.hold_until = min(now + duration, started + limits.longest)
        self.hold_started_at = started
        events = [
            NewEvent(
                self.id,
                EventKind.HELD,
                now,
                {"until": self.hold_until.isoformat(), "carrying": carried},
                actor_id=actor_id,
            )
        ]
        robot = self.robot_id
        if robot is not None and not carried and not self.status.is_terminal:
            # Nothing in the gripper: the robot is freed at once for other work.
            self.status = DeliveryStatus.WAITING
            self._unassign(now)
            events.append(self._released(now, robot, reason="wait"))
            return events
        if self.status is DeliveryStatus.ACTIVE:
            events.append(
                NewEvent(
                    self.id,
                    EventKind.PAUSED,
                    now,
                    {"robot_id": robot, "until": self.hold_until.isoformat()},
                    robot_id=robot,
                )
            )
        if self.status in (DeliveryStatus.QUEUED, DeliveryStatus.ACTIVE):
            self.status = DeliveryStatus.WAITING
        return events

    def end_hold(self, now: datetime) -> list[NewEvent]:
        """The Wait hold timed out: back to queued (or active, when a robot holds it)."""
        self.feedback = None
        self.hold_until = None
        self.hold_started_at = None
        self.status = DeliveryStatus.ACTIVE if self.robot_id else DeliveryStatus.QUEUED
        self.updated_at = now
        return [NewEvent(self.id, EventKind.HOLD_RELEASED, now, {"reason": "timeout"})]

    def priority_changed(
        self,
        before: Mapping[str, Any] | None,
        after: Mapping[str, Any] | None,
        now: datetime,
        cause: str,
    ) -> NewEvent:
        """The event of a discrete change of P' (components as JSON, None: not ranked)."""
        return NewEvent(
            self.id,
            EventKind.PRIORITY_CHANGED,
            now,
            {"cause": cause, "before": before, "after": after},
        )

    def apply_plan(self, plan: Plan, now: datetime) -> list[NewEvent]:
        """Plan the task with a library version (from the start); held tasks stay held."""
        held = (
            self.feedback is FeedbackKind.WAIT
            and self.hold_until is not None
            and now < self.hold_until
        )
        self.sequence = plan
        self.library_version = plan.version
        self.checkpoint = -1
        self.module_index = 0
        self.next_room = next_room(plan, -1)
        self.status = DeliveryStatus.WAITING if held else DeliveryStatus.QUEUED
        self.updated_at = now
        return [
            NewEvent(
                self.id,
                EventKind.PLANNED,
                now,
                {
                    "library_version": plan.version,
                    "subtasks": [s.name for s in plan.subtasks],
                    "modules": sum(len(s.modules) for s in plan.subtasks),
                },
            )
        ]

    def submitted(self, now: datetime) -> list[NewEvent]:
        """The events of a newly stored task: submitted, and needs_input when unplanned."""
        events = [
            NewEvent(
                self.id,
                EventKind.SUBMITTED,
                now,
                {
                    "command": self.order.command,
                    "from_room": self.order.from_room,
                    "to_room": self.order.to_room,
                    "deadline": self.order.deadline.isoformat(),
                },
                actor_id=self.order.user_id,
            )
        ]
        if self.status is DeliveryStatus.NEEDS_INPUT:
            events.append(
                NewEvent(
                    self.id,
                    EventKind.NEEDS_INPUT,
                    now,
                    {
                        "command": self.order.command,
                        "user_id": self.order.user_id,
                        "message": f"no library entry for command {self.order.command!r}: send the "
                        "module sequence to use (subtasks of navigate, go_to_room, find_object, "
                        "release_object)",
                    },
                )
            )
        return events

    def renew(self, now: datetime, lease: timedelta) -> None:
        """Extend the lease of an open task a robot holds."""
        if not self.status.is_terminal and self.robot_id is not None:
            self.lease_expires_at = now + lease

    def take(self, robot_id: str, now: datetime, lease: timedelta) -> list[NewEvent]:
        """Make this the robot's current task under a new fencing token."""
        self.robot_id = robot_id
        self.lease_token += 1
        self.lease_expires_at = now + lease
        self.suspended = False
        if self.status is DeliveryStatus.QUEUED:
            self.status = DeliveryStatus.ACTIVE
        self.updated_at = now
        return self.mark_late(now)

    def take_over(self, robot_id: str, now: datetime) -> NewEvent:
        """Another robot's lease expired: go back to before its pick-up (not in our gripper)."""
        if self.sequence is None:
            raise unplanned(self)
        previous = self.robot_id
        was = self.checkpoint
        self.checkpoint = safe_checkpoint(self.sequence, was)
        self.module_index = 0
        self.next_room = next_room(self.sequence, self.checkpoint)
        return NewEvent(
            self.id,
            EventKind.TAKEN_OVER,
            now,
            {"previous_robot": previous, "checkpoint": self.checkpoint, "was_checkpoint": was},
            robot_id=robot_id,
        )

    def claimed(
        self,
        robot_id: str,
        robot_room: str | None,
        position: int,
        components: Mapping[str, Any],
        now: datetime,
    ) -> NewEvent:
        """The event of a claim: where the robot was, the position and P' at the time."""
        return NewEvent(
            self.id,
            EventKind.CLAIMED,
            now,
            {
                "robot_id": robot_id,
                "robot_room": robot_room,
                "position": position,
                "components": dict(components),
            },
            robot_id=robot_id,
        )

    def suspend(self, now: datetime) -> None:
        """Leave the task for another; it resumes from its checkpoint."""
        self.suspended = True
        self.module_index = 0
        self.updated_at = now

    def resume(self, now: datetime, robot_id: str, after: int | None) -> list[NewEvent]:
        """Come back to a suspended task (``after``: the task left for it, if any)."""
        self.suspended = False
        return [
            NewEvent(
                self.id,
                EventKind.RESUMED,
                now,
                {"checkpoint": self.checkpoint, "after": after},
                robot_id=robot_id,
            )
        ]

    def enter(self, robot_room: str | None, now: datetime) -> list[NewEvent]:
        """Skip the leading moves to the room the robot is already in, subtask by subtask.

        When that finishes the whole task it is done (its status says so).
        """
        if self.sequence is None:
            raise unplanned(self)
        events: list[NewEvent] = []
        while self.module_index == 0:
            subtask = next_subtask(self.sequence, self.checkpoint)
            if subtask is None:
                break
            skip = skip_count(subtask, robot_room)
            if skip == 0:
                break
            events.append(
                NewEvent(
                    self.id,
                    EventKind.MODULES_SKIPPED,
                    now,
                    {
                        "subtask": self.checkpoint + 1,
                        "modules": [m.module for m in subtask.modules[:skip]],
                        "robot_room": robot_room,
                    },
                    robot_id=self.robot_id,
                )
            )
            self.module_index = skip
            if skip < len(subtask.modules):
                break
            events.extend(self.finish_subtask(now))
            if self.status.is_terminal:
                break
        return events

    def finish_subtask(self, now: datetime) -> list[NewEvent]:
        """Move the checkpoint past the current subtask; after the last one, done."""
        if self.sequence is None:
            raise unplanned(self)
        self.checkpoint += 1
        self.module_index = 0
        self.attempts = 0
        self.next_room = next_room(self.sequence, self.checkpoint)
        events = [
            NewEvent(
                self.id,
                EventKind.CHECKPOINT,
                now,
                {
                    "checkpoint": self.checkpoint,
                    "subtask": self.sequence.subtasks[self.checkpoint].name,
                },
                robot_id=self.robot_id,
            )
        ]
        if is_finished(self.sequence, self.checkpoint):
            events.extend(self.finish(DeliveryStatus.DONE, now))
        return events

    def module_done(
        self,
        now: datetime,
        steps: int,
        robot_room: str | None,
        started_in: str | None = None,
    ) -> list[NewEvent]:
        """The current module reached its goal in ``steps``; a finished subtask checkpoints."""
        if self.sequence is None:
            raise unplanned(self)
        subtask = self.sequence.subtasks[self.checkpoint + 1]
        call = subtask.modules[self.module_index]
        events = [
            NewEvent(
                self.id,
                EventKind.MODULE_DONE,
                now,
                {
                    "subtask": self.checkpoint + 1,
                    "module_index": self.module_index,
                    "module": call.module,
                    "params": dict(call.params),
                    "steps": steps,
                    "robot_room": robot_room,
                    "started_in": started_in,
                },
                robot_id=self.robot_id,
            )
        ]
        self.module_index += 1
        if self.module_index >= len(subtask.modules):
            events.extend(self.finish_subtask(now))
        return events

    def module_stuck(self, now: datetime, reason: str, max_attempts: int) -> list[NewEvent]:
        """The current module got stuck: retry it, or fail after ``max_attempts``."""
        call = self.current_call()
        self.attempts += 1
        if self.attempts >= max_attempts:
            why = (
                f"stuck in {call.module}"
                + (f"(room={call.params['room']})" if "room" in call.params else "")
                + f" {self.attempts} times: {reason}"
            )
            return self.finish(DeliveryStatus.FAILED, now, reason=why)
        return [
            NewEvent(
                self.id,
                EventKind.RETRY,
                now,
                {
                    "attempt": self.attempts,
                    "max_attempts": max_attempts,
                    "module": call.module,
                    "reason": reason,
                },
                robot_id=self.robot_id,
            )
        ]

    def door_changed(self, room: str, is_open: bool, now: datetime) -> list[NewEvent]:
        """A door the robot saw opened or closed while it worked on this task."""
        return [
            NewEvent(
                self.id,
                EventKind.DOOR_CHANGED,
                now,
                {"room": room, "open": is_open},
                robot_id=self.robot_id,
            )
        ]


@dataclass(frozen=True, slots=True)
class QueueEntry:
    """The few fields of an open task that ordering needs (loaded for every open task)."""

    id: int
    order: Order
    status: DeliveryStatus
    feedback: FeedbackKind | None
    hold_until: datetime | None
    robot_id: str | None
    lease_expires_at: datetime | None
    checkpoint: int
    late: bool
    eta_delivered_at: datetime | None = None
    """When the optimiser's plan says it is delivered (its place in the robot's plan)."""


@dataclass(frozen=True, slots=True)
class NewEvent:
    """An event to append; ``delivery_id`` None for robot- or world-level events."""

    delivery_id: int | None
    kind: EventKind
    at: datetime
    data: Mapping[str, Any] = field(default_factory=dict)
    robot_id: str | None = None
    actor_id: int | None = None


def decision_event(
    kind: EventKind,
    delivery_id: int,
    why: Mapping[str, Any],
    now: datetime,
    robot_id: str,
) -> NewEvent:
    """A dispatch decision (switched out or in, declined) recorded on one task."""
    return NewEvent(delivery_id, kind, now, why, robot_id=robot_id)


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

    def stored_event(self, delivery_id: int | None, actor_id: int) -> NewEvent:
        """The event of storing this version (for a delivery's request, or none)."""
        return NewEvent(
            delivery_id,
            EventKind.LIBRARY_UPDATED,
            self.created_at,
            {"command": self.command, "version": self.version, "reason": self.reason},
            actor_id=actor_id,
        )


@dataclass(frozen=True, slots=True)
class TravelStat:
    """A learned cost: the running mean of ``samples`` observations, in steps."""

    mean_steps: float
    samples: int
