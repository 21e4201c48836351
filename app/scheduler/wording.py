"""Plain language: what a delivery is doing now (``status_text``) and why it stands where
it does in the queue (``position_reason``), in one sentence each.

Pure: the words come from the delivery's view, the queue item ahead of it and, for a
robot at a closed door, since when it has waited.  Times are written in UTC ("10:02
UTC"); the dashboard shows its own local times beside them.
"""

from __future__ import annotations

from datetime import UTC, datetime

from app.core.modules import ModuleName
from app.scheduler.model import DeliveryStatus, FeedbackKind
from app.scheduler.notices import span
from app.scheduler.priority import DispatchClass
from app.scheduler.views import DeliveryView, ModuleState, QueueItem

FEEDBACK_GAP = 1.0
"""A feedback term this much above the other's is what puts a task ahead."""


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, 11th, 21st …"""
    if 10 <= n % 100 <= 20:
        return f"{n}th"
    return f"{n}{({1: 'st', 2: 'nd', 3: 'rd'}).get(n % 10, 'th')}"


def clock(at: datetime) -> str:
    """ "10:02 UTC"."""
    return at.astimezone(UTC).strftime("%H:%M UTC")


def status_text(
    view: DeliveryView,
    *,
    door_wait_since: datetime | None = None,
    set_aside_at: str | None = None,
) -> str:
    """What the delivery is doing, e.g. "on its way to room2 to pick up".

    ``set_aside_at``: the room whose closed door the delivery was set aside for (while
    that door stays closed)."""
    d = view.delivery
    s = d.status
    if s is DeliveryStatus.DONE:
        when = view.delivered_at or d.finished_at
        late = view.lateness_s or 0.0
        how = f"late by {span(late)}" if late > 0 else f"on time by {span(late)}"
        return f"delivered to {d.order.to_room} at {clock(when)}, {how}" if when else "delivered"
    if s is DeliveryStatus.FAILED:
        return f"failed: {d.failure_reason or 'no reason given'}"
    if s is DeliveryStatus.CANCELLED:
        return "cancelled"
    if s is DeliveryStatus.NEEDS_INPUT:
        return f"needs a module sequence for “{d.order.command}” from its owner"
    if s is DeliveryStatus.WAITING:
        until = f" until {clock(d.hold_until)}" if d.hold_until else ""
        return f"held by Wait{until}; Critical or Minor lets it go"
    if s is DeliveryStatus.QUEUED:
        if set_aside_at is not None:
            return f"set aside: {set_aside_at}'s door is closed"
        if view.position == 1:
            return "next for the robot"
        return f"in the queue, {ordinal(view.position)} in line" if view.position else "queued"
    # active
    current = next(
        (m for sub in view.sequence for m in sub.modules if m.state is ModuleState.CURRENT), None
    )
    carrying = d.order.from_room is not None and d.checkpoint >= 0
    heading_to = d.order.to_room if carrying or d.order.from_room is None else d.order.from_room
    room = (current.params.get("room") if current else None) or heading_to
    if door_wait_since is not None:
        return f"waiting for {room}'s door since {clock(door_wait_since)}"
    if current is None:
        return "the robot is about to start on it"
    if current.module == ModuleName.FIND_OBJECT:
        return f"looking for the object in {d.order.from_room or room}"
    if current.module == ModuleName.RELEASE_OBJECT:
        return f"putting the object down in {d.order.to_room}"
    if carrying:
        return f"on its way to {d.order.to_room} with the object"
    if d.order.from_room is not None:
        return f"on its way to {d.order.from_room} to pick up"
    return f"on its way to {d.order.to_room}"


def position_reason(item: QueueItem, ahead: QueueItem | None) -> str:
    """Why ``item`` is where it is, from the priority terms and the one just ahead."""
    head = f"{ordinal(item.position)}: "
    p = item.priority
    if ahead is None:
        if item.dispatch is DispatchClass.IN_PROGRESS:
            return head + "the robot is working on it"
        if item.entry.feedback is FeedbackKind.CRITICAL:
            return head + "it is marked Critical"
        if p.location > 0 and item.entry.order.from_room:
            return head + f"first in line; the robot is already in {item.entry.order.from_room}"
        return head + "first in line"
    a, q = ahead.priority, f"#{ahead.delivery_id}"
    if ahead.dispatch < item.dispatch:
        why = {
            DispatchClass.IN_PROGRESS: f"{q} is already under way",
            DispatchClass.READY: f"{q} is ready to go",
            DispatchClass.HELD: f"{q} is held by Wait",
        }[ahead.dispatch]
        if item.dispatch is DispatchClass.HELD:
            return head + f"held by Wait; {why}"
        if item.dispatch is DispatchClass.NEEDS_INPUT:
            return head + f"it needs a module sequence first; {why}"
        return head + why
    if a.feedback - p.feedback >= FEEDBACK_GAP:
        return head + f"{q} is marked Critical"
    if p.feedback - a.feedback >= FEEDBACK_GAP or item.entry.feedback is FeedbackKind.MINOR:
        return head + f"it is marked Minor; {q} is not"
    if a.total < p.total:
        return head + f"{q} comes first on the planner's shortest route"
    gains = sorted(
        [
            (a.deadline - p.deadline, f"{q} is due sooner"),
            (
                a.location - p.location,
                f"the robot is already in {ahead.entry.order.from_room} for {q}",
            ),
            (a.order - p.order, f"{q} was asked for earlier"),
        ],
        key=lambda g: -g[0],
    )
    reasons = [text for gain, text in gains if gain > 1e-9][:2]
    return head + ("; ".join(reasons) if reasons else f"{q} was asked for earlier")


__all__ = ["clock", "ordinal", "position_reason", "status_text"]
