"""Eq (5): sequence adjustment at check events.

At a check event (the robot recognises a room, finishes or gets stuck in a subtask, a
door changes), the planner looks for another queued task j whose next subtask starts
where the robot is (Pos_j ∋ robot room) and decides whether j goes first.  The rules:

1. **Work here first.**  A task whose next subtask is done in the robot's room is never
   left for another: the robot that reached room2 for task i's pick-up picks it up.
2. **Switch while passing** (:func:`decide_switch`).  With an active task i heading
   elsewhere, a candidate j in the robot's room goes first when every task the robot
   holds keeps a slack above the threshold *after the detour*: slack = time to the
   deadline − (j's estimated remaining time + the task's remaining time from where j
   ends).  i is suspended and resumes from its checkpoint.
3. **Natural next** (:func:`decide_next`).  At a boundary — the robot finished in room
   R and has no current task — the task Eq (3)–(4) would run next (a suspended task
   to resume, or the top ready task) is *next up*.  If next up starts elsewhere, a
   candidate that starts in R is taken first under the same slack rule, applied to
   next up and to every suspended task.  Otherwise next up runs (resumed or claimed).
4. The gripper's capacity is respected (a pick-up needs a free hand); a Critical task
   beats everything: a Critical next up or active task is not delayed for a normal
   one, and a Critical candidate in the room goes first without the slack test.
   Tasks under Wait are never candidates.  With adjustment off, nothing here runs.

Every decision is a value (:class:`SwitchDecision`) with its reason, so it can be
recorded as an event and so experiments can turn adjustment off (``enabled=False``)
and compare.  Pure: ``now`` and the travel costs are arguments.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from enum import StrEnum
from typing import Any

from app.scheduler.estimates import TravelCosts, place_after
from app.scheduler.library import fits_gripper, load_after, next_room, next_subtask
from app.scheduler.model import Plan


class SwitchReason(StrEnum):
    """Why the planner did or did not switch."""

    SWITCH = "switch"
    """Slack above the threshold after the detour and the gripper allows it: switched."""
    NATURAL_NEXT = "natural_next"
    """At a boundary, a task that starts in the robot's room goes before next up."""
    DISABLED = "disabled"
    """Sequence adjustment is turned off."""
    NO_ACTIVE_TASK = "no_active_task"
    """The robot holds no task to switch away from (and nothing is next up)."""
    NO_POSITION = "no_position"
    """The robot does not know which room it is in."""
    NO_CANDIDATE = "no_candidate"
    """No other queued task has its next subtask in the robot's room."""
    WORK_HERE = "work_here"
    """The active (or next-up) task's next subtask is done in this room: it goes on."""
    LOW_SLACK = "low_slack"
    """A candidate exists but some task's slack after the detour is too small."""
    GRIPPER_FULL = "gripper_full"
    """Every candidate would pick up an object and the gripper is full."""
    MID_SUBTASK = "mid_subtask"
    """The active task picked up an object within its current subtask: finish that first."""
    CRITICAL = "critical"
    """The active or next-up task is Critical: a normal task does not delay it."""
    PLANNED = "planned"
    """Optimise mode: the optimiser's order gains more than the margin over going on."""
    GOING_ON = "going_on"
    """Optimise mode: the robot's own plan is kept (no order gains more than the margin)."""


SWITCHING_REASONS = frozenset(
    {SwitchReason.SWITCH, SwitchReason.NATURAL_NEXT, SwitchReason.PLANNED}
)
"""The reasons with which a decision changes what the robot does."""


@dataclass(frozen=True, slots=True)
class HeldTask:
    """A task whose deadline a detour delays: one the robot holds (the current one, or
    one it switched away from), or the queued task that is next up.

    ``critical`` is True when its user's last feedback is Critical.
    """

    id: int
    deadline: datetime
    plan: Plan
    checkpoint: int
    module_index: int
    current: bool
    critical: bool = False


@dataclass(frozen=True, slots=True)
class Candidate:
    """A queued task the robot could take; ``priority`` is its P' for this robot."""

    id: int
    plan: Plan
    checkpoint: int
    priority: float
    critical: bool = False


@dataclass(frozen=True, slots=True)
class SwitchDecision:
    """The outcome of Eq (5) at one check event.

    ``switch`` is True only with ``reason`` SWITCH or NATURAL_NEXT, and then ``to_task``
    is the task whose next subtask runs now and ``from_task`` the one that waits (the
    active task, resumed from its checkpoint later, or the next-up task).  ``slack_s``
    is the smallest slack after the detour among the tasks it delays (None when not
    computed); ``declined`` lists the candidates looked at and not taken, with why.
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


def end_place(plan: Plan, checkpoint: int, module_index: int, origin: str | None) -> str | None:
    """Where the robot is once ``plan`` is finished from its position, starting at ``origin``."""
    place = origin
    for s_index in range(checkpoint + 1, len(plan.subtasks)):
        start = module_index if s_index == checkpoint + 1 else 0
        for call in plan.subtasks[s_index].modules[start:]:
            place = place_after(call, place)
    return place


def slack_after_detour(
    task: HeldTask,
    detour: Candidate,
    now: datetime,
    robot_room: str,
    costs: TravelCosts,
    step_s: float,
) -> float:
    """``task``'s slack if the robot first finishes ``detour`` from ``robot_room``.

    slack = time to the deadline − (detour's remaining steps from the robot's room +
    ``task``'s remaining steps from its checkpoint, starting where the detour ends)
    × ``step_s``.  The detour is counted to its end: with one gripper, a pick-up is
    followed by its own drop-off before anything else.
    """
    detour_steps = costs.remaining_steps(detour.plan, detour.checkpoint, 0, robot_room)
    place = end_place(detour.plan, detour.checkpoint, 0, robot_room)
    # A task resumed after the detour restarts its subtask from the checkpoint.
    rest = costs.remaining_steps(task.plan, task.checkpoint, 0, place)
    return (task.deadline - now).total_seconds() - (detour_steps + rest) * step_s


@dataclass(frozen=True, slots=True)
class _Context:
    robot_room: str
    now: datetime
    costs: TravelCosts
    step_s: float
    threshold_s: float
    capacity: int


def _candidates_here(
    candidates: Sequence[Candidate], robot_room: str, exclude: set[int]
) -> list[Candidate]:
    """Candidates whose next subtask is in ``robot_room``, in P' order (then lower id)."""
    return sorted(
        (
            c
            for c in candidates
            if c.id not in exclude and next_room(c.plan, c.checkpoint) == robot_room
        ),
        key=lambda c: (-c.priority, c.id),
    )


def _try_candidates(
    here: Sequence[Candidate],
    delayed: Sequence[HeldTask],
    load: int,
    ctx: _Context,
) -> tuple[Candidate | None, float | None, list[tuple[int, SwitchReason]]]:
    """The first candidate that fits the gripper and keeps every delayed task's slack.

    Returns (the candidate or None, the smallest slack of the last one tested, declined).
    A Critical candidate needs no slack test; a Critical delayed task is not delayed
    for a normal candidate.
    """
    declined: list[tuple[int, SwitchReason]] = []
    slack: float | None = None
    guarded = any(t.critical for t in delayed)
    for candidate in here:
        subtask = next_subtask(candidate.plan, candidate.checkpoint)
        if subtask is None or not fits_gripper(subtask, load, ctx.capacity):
            declined.append((candidate.id, SwitchReason.GRIPPER_FULL))
            continue
        if candidate.critical:
            return candidate, slack, declined
        if guarded:
            declined.append((candidate.id, SwitchReason.CRITICAL))
            continue
        slack = min(
            (
                slack_after_detour(t, candidate, ctx.now, ctx.robot_room, ctx.costs, ctx.step_s)
                for t in delayed
            ),
            default=float("inf"),
        )
        if slack > ctx.threshold_s:
            return candidate, slack, declined
        declined.append((candidate.id, SwitchReason.LOW_SLACK))
    return None, slack, declined


def _refusal(declined: Sequence[tuple[int, SwitchReason]]) -> SwitchReason:
    """The reason to report when no candidate was taken (the most telling one)."""
    reasons = {why for _, why in declined}
    for reason in (SwitchReason.LOW_SLACK, SwitchReason.CRITICAL):
        if reason in reasons:
            return reason
    return SwitchReason.GRIPPER_FULL


def _decision(robot_room: str | None, threshold_s: float) -> Callable[..., SwitchDecision]:
    def make(reason: SwitchReason, message: str, **kw: Any) -> SwitchDecision:
        return SwitchDecision(
            switch=reason in SWITCHING_REASONS,
            reason=reason,
            message=message,
            robot_room=robot_room,
            threshold_s=threshold_s,
            **kw,
        )

    return make


def _fmt(slack: float | None) -> str:
    return "-" if slack is None else f"{slack:.1f} s"


def _first_here(
    decision: Callable[..., SwitchDecision],
    here: Sequence[Candidate],
    delayed: Sequence[HeldTask],
    load: int,
    ctx: _Context,
    *,
    switch: SwitchReason,
    from_task: int,
    where: str,
    then: str,
    otherwise: str,
) -> SwitchDecision:
    """Take the first candidate ``here`` the slack rule allows (``switch``), or say why not.

    ``delayed`` are the tasks the detour delays; the messages say ``where`` the robot
    is, what happens ``then`` on a switch and ``otherwise`` when none is taken.
    """
    chosen, slack, declined = _try_candidates(here, delayed, load, ctx)
    if chosen is not None:
        return decision(
            switch,
            f"task {chosen.id} starts in {ctx.robot_room} {where}; slack after the detour "
            f"{_fmt(slack)} > threshold {ctx.threshold_s:.1f} s, so {then}",
            from_task=from_task,
            to_task=chosen.id,
            slack_s=slack,
            declined=tuple(declined),
        )
    reason = _refusal(declined)
    return decision(
        reason,
        f"no task in {ctx.robot_room} goes first ({reason.value}, slack after the detour "
        f"{_fmt(slack)}, threshold {ctx.threshold_s:.1f} s): {otherwise}",
        from_task=from_task,
        slack_s=slack,
        declined=tuple(declined),
    )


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
    """Eq (5) with an active task: switch to a candidate in the robot's room, or not.

    Rules 1, 2 and 4 of the module docstring.  Candidates are tried in P' order
    (higher first, then lower id); the slack test uses the *smallest* slack after the
    detour among the held tasks, because every one of them is delayed by it.
    Contract: ``held`` has at most one ``current`` task; candidates the robot already
    holds are ignored.
    """
    decision = _decision(robot_room, threshold_s)
    if not enabled:
        return decision(SwitchReason.DISABLED, "sequence adjustment is off")
    current = next((h for h in held if h.current), None)
    if current is None:
        return decision(SwitchReason.NO_ACTIVE_TASK, "the robot holds no active task")
    if robot_room is None:
        return decision(SwitchReason.NO_POSITION, "the robot does not know where it is")
    if next_room(current.plan, current.checkpoint) == robot_room:
        return decision(
            SwitchReason.WORK_HERE,
            f"task {current.id}'s next subtask is done in {robot_room}, where the robot is",
            from_task=current.id,
        )
    if load_after(current.plan, current.checkpoint, current.module_index) != load_after(
        current.plan, current.checkpoint
    ):
        # Resuming from the checkpoint would redo a pick-up with the object in hand.
        return decision(
            SwitchReason.MID_SUBTASK,
            f"task {current.id} holds an object picked up in its current subtask",
            from_task=current.id,
        )
    here = _candidates_here(candidates, robot_room, {h.id for h in held})
    if not here:
        return decision(SwitchReason.NO_CANDIDATE, f"no queued task starts in {robot_room}")
    ctx = _Context(robot_room, now, costs, step_s, threshold_s, capacity)
    return _first_here(
        decision,
        here,
        held,
        robot_load(held),
        ctx,
        switch=SwitchReason.SWITCH,
        from_task=current.id,
        where="where the robot is",
        then=f"it goes first and task {current.id} resumes from its checkpoint after",
        otherwise=f"task {current.id} goes on",
    )


def decide_next(
    *,
    robot_room: str | None,
    held: Sequence[HeldTask],
    next_up: HeldTask | None,
    candidates: Sequence[Candidate],
    now: datetime,
    costs: TravelCosts,
    step_s: float,
    threshold_s: float,
    capacity: int,
    enabled: bool = True,
) -> SwitchDecision:
    """Eq (5) at a boundary (no current task): the natural next task, or next up.

    ``held`` are the tasks the robot suspended (none is ``current``); ``next_up`` is
    what Eq (3)–(4) would run now (a suspended task to resume, or the top ready task),
    None when there is nothing.  A candidate starting in ``robot_room`` is taken before
    next up when it fits the gripper and the slack after the detour of next up and of
    every held task stays above the threshold (rule 3; rule 4 for Critical).  With
    ``switch`` False the caller runs next up as Eq (3)–(4) say.
    """
    decision = _decision(robot_room, threshold_s)
    if not enabled:
        return decision(SwitchReason.DISABLED, "sequence adjustment is off")
    if robot_room is None:
        return decision(SwitchReason.NO_POSITION, "the robot does not know where it is")
    if next_up is None:
        return decision(SwitchReason.NO_ACTIVE_TASK, "nothing is next up")
    if next_room(next_up.plan, next_up.checkpoint) == robot_room:
        return decision(
            SwitchReason.WORK_HERE,
            f"task {next_up.id}, next up, starts its next subtask in {robot_room}",
            from_task=next_up.id,
        )
    held_ids = {h.id for h in held}
    here = _candidates_here(candidates, robot_room, held_ids | {next_up.id})
    if not here:
        return decision(SwitchReason.NO_CANDIDATE, f"no queued task starts in {robot_room}")
    delayed = [*held] if next_up.id in held_ids else [*held, next_up]
    ctx = _Context(robot_room, now, costs, step_s, threshold_s, capacity)
    return _first_here(
        decision,
        here,
        delayed,
        robot_load(held),
        ctx,
        switch=SwitchReason.NATURAL_NEXT,
        from_task=next_up.id,
        where="where the robot finished",
        then=f"it goes before task {next_up.id}",
        otherwise=f"task {next_up.id} is next",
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
