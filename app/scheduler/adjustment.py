"""Eq (5): sequence adjustment at check events.

At a check event (the robot recognises a room, finishes or gets stuck in a subtask, a
door changes), the planner looks for another queued task j whose next subtask starts
where the robot is (Pos_j ∋ robot room).  If one exists and the robot's work can afford
it — the slack of every task the robot holds, ``time to deadline − estimated remaining
time``, exceeds the threshold — and the gripper can take what j's next subtask picks up,
the robot switches: it runs j's next subtask now and resumes the task it left from that
task's checkpoint afterwards.  Otherwise it keeps going.

The decision is a value (:class:`SwitchDecision`) with its reason, so it can be
recorded as an event and so experiments can turn adjustment off (``enabled=False``)
and compare.  Pure: ``now`` and the travel costs are arguments.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from enum import StrEnum
from typing import Any

from app.scheduler.estimates import TravelCosts
from app.scheduler.library import fits_gripper, load_after, next_room, next_subtask
from app.scheduler.model import Plan


class SwitchReason(StrEnum):
    """Why the planner did or did not switch."""

    SWITCH = "switch"
    """Slack above the threshold and the gripper allows it: switched."""
    DISABLED = "disabled"
    """Sequence adjustment is turned off."""
    NO_ACTIVE_TASK = "no_active_task"
    """The robot holds no task to switch away from."""
    NO_POSITION = "no_position"
    """The robot does not know which room it is in."""
    NO_CANDIDATE = "no_candidate"
    """No other queued task has its next subtask in the robot's room."""
    LOW_SLACK = "low_slack"
    """A candidate exists but the robot's tasks have too little slack."""
    GRIPPER_FULL = "gripper_full"
    """Every candidate would pick up an object and the gripper is full."""
    MID_SUBTASK = "mid_subtask"
    """The active task picked up an object within its current subtask: finish that first."""


@dataclass(frozen=True, slots=True)
class HeldTask:
    """A task the robot holds: the current one, or one it switched away from."""

    id: int
    deadline: datetime
    plan: Plan
    checkpoint: int
    module_index: int
    current: bool


@dataclass(frozen=True, slots=True)
class Candidate:
    """A queued task the robot could take; ``priority`` is its P' for this robot."""

    id: int
    plan: Plan
    checkpoint: int
    priority: float


@dataclass(frozen=True, slots=True)
class SwitchDecision:
    """The outcome of Eq (5) at one check event.

    ``switch`` is True only with ``reason`` SWITCH, and then ``to_task`` is the task
    whose next subtask runs now and ``from_task`` the one resumed later.  ``slack_s``
    is the smallest slack among the held tasks (None when not computed); ``declined``
    lists the candidates looked at and not taken, with why.
    """

    switch: bool
    reason: SwitchReason
    message: str
    robot_room: str | None
    threshold_s: float
    from_task: int | None = None
    to_task: int | None = None
    slack_s: float | None = None
    declined: tuple[tuple[int, SwitchReason], ...] = ()

    def to_json(self) -> dict[str, Any]:
        """For the events that record the decision."""
        return {
            "switch": self.switch,
            "reason": self.reason.value,
            "message": self.message,
            "robot_room": self.robot_room,
            "threshold_s": self.threshold_s,
            "from_task": self.from_task,
            "to_task": self.to_task,
            "slack_s": None if self.slack_s is None else round(self.slack_s, 3),
            "declined": [[task, why.value] for task, why in self.declined],
        }


def robot_load(held: Sequence[HeldTask]) -> int:
    """Objects in the robot's gripper: what its held tasks have picked up so far."""
    return sum(load_after(h.plan, h.checkpoint, h.module_index if h.current else 0) for h in held)


def slack_s(
    task: HeldTask, now: datetime, robot_room: str | None, costs: TravelCosts, step_s: float
) -> float:
    """Time to the deadline minus the estimated time to finish ``task`` from here."""
    module_index = task.module_index if task.current else 0
    remaining = costs.remaining_steps(task.plan, task.checkpoint, module_index, robot_room)
    return (task.deadline - now).total_seconds() - remaining * step_s


def decide_switch(
    *,
    robot_room: str | None,
    held: Sequence[HeldTask],
    candidates: Sequence[Candidate],
    now: datetime,
    costs: TravelCosts,
    step_s: float,
    threshold_s: float,
    capacity: int,
    enabled: bool = True,
) -> SwitchDecision:
    """Eq (5): switch to a candidate whose next subtask is in the robot's room, or not.

    Candidates are tried in P' order (higher first, then lower id).  The slack test uses
    the *smallest* slack among the held tasks, because every one of them is delayed by
    the detour.  Contract: ``held`` has at most one ``current`` task; candidates the
    robot already holds are ignored.
    """

    def decision(reason: SwitchReason, message: str, **kw: Any) -> SwitchDecision:
        return SwitchDecision(
            switch=reason is SwitchReason.SWITCH,
            reason=reason,
            message=message,
            robot_room=robot_room,
            threshold_s=threshold_s,
            **kw,
        )

    if not enabled:
        return decision(SwitchReason.DISABLED, "sequence adjustment is off")
    current = next((h for h in held if h.current), None)
    if current is None:
        return decision(SwitchReason.NO_ACTIVE_TASK, "the robot holds no active task")
    if robot_room is None:
        return decision(SwitchReason.NO_POSITION, "the robot does not know where it is")
    if load_after(current.plan, current.checkpoint, current.module_index) != load_after(
        current.plan, current.checkpoint
    ):
        # Resuming from the checkpoint would redo a pick-up with the object in hand.
        return decision(
            SwitchReason.MID_SUBTASK,
            f"task {current.id} holds an object picked up in its current subtask",
            from_task=current.id,
        )
    held_ids = {h.id for h in held}
    here = sorted(
        (
            c
            for c in candidates
            if c.id not in held_ids and next_room(c.plan, c.checkpoint) == robot_room
        ),
        key=lambda c: (-c.priority, c.id),
    )
    if not here:
        return decision(SwitchReason.NO_CANDIDATE, f"no queued task starts in {robot_room}")
    slack = min(slack_s(h, now, robot_room, costs, step_s) for h in held)
    if slack <= threshold_s:
        return decision(
            SwitchReason.LOW_SLACK,
            f"slack {slack:.1f} s ≤ threshold {threshold_s:.1f} s: task {current.id} goes on",
            from_task=current.id,
            slack_s=slack,
            declined=tuple((c.id, SwitchReason.LOW_SLACK) for c in here),
        )
    load = robot_load(held)
    declined: list[tuple[int, SwitchReason]] = []
    for candidate in here:
        subtask = next_subtask(candidate.plan, candidate.checkpoint)
        if subtask is not None and fits_gripper(subtask, load, capacity):
            return decision(
                SwitchReason.SWITCH,
                f"task {candidate.id} starts in {robot_room} where the robot is; "
                f"slack {slack:.1f} s > threshold {threshold_s:.1f} s, so it goes first "
                f"and task {current.id} resumes from its checkpoint after",
                from_task=current.id,
                to_task=candidate.id,
                slack_s=slack,
                declined=tuple(declined),
            )
        declined.append((candidate.id, SwitchReason.GRIPPER_FULL))
    return decision(
        SwitchReason.GRIPPER_FULL,
        f"the gripper is full ({load}/{capacity}): no pick-up in {robot_room} now",
        from_task=current.id,
        slack_s=slack,
        declined=tuple(declined),
    )


def pick_resume(
    suspended: Sequence[HeldTask], priorities: dict[int, float], load: int, capacity: int
) -> HeldTask | None:
    """Which task the robot left should it resume now (None: none fits the gripper).

    Among suspended tasks whose next subtask fits the gripper, the one with the highest
    P' (then the lowest id).
    """
    fitting = [
        h
        for h in suspended
        if (s := next_subtask(h.plan, h.checkpoint)) is not None and fits_gripper(s, load, capacity)
    ]
    if not fitting:
        return None
    return min(fitting, key=lambda h: (-priorities.get(h.id, 0.0), h.id))
