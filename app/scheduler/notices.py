"""Notices: what a delivery's owner and the operators are told as it goes.

Pure: :func:`notice_for` turns a stored delivery event into a :class:`Notice` (or
nothing).  The live feed sends each one to the owner and the operators; the webhook
outbox sends it on.  A new kind is one member of :class:`NoticeKind`, one event kind
in :data:`NOTICE_EVENTS` and one branch of :func:`notice_for` (``at_risk`` events come
from :mod:`app.scheduler.at_risk`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from enum import StrEnum
from typing import Any

from app.scheduler.model import EventKind, EventRecord, Order


class NoticeKind(StrEnum):
    """Why a notice is sent."""

    PICKED_UP = "picked_up"
    """The robot has the object (the first subtask of a delivery with a departure room)."""
    DELIVERED = "delivered"
    """Done; with how early or late."""
    FAILED = "failed"
    """Given up, with the reason."""
    STALLED = "stalled"
    """The robot has waited at a closed door for longer than the stall notice time."""
    AT_RISK = "at_risk"
    """The planned arrival passes the deadline."""


@dataclass(frozen=True, slots=True)
class DeliveryBrief:
    """What a notice needs to know of its delivery: its id and what was asked."""

    id: int
    order: Order


@dataclass(frozen=True, slots=True)
class Notice:
    """One notice: for ``user_id`` (the owner) and every operator.

    ``event_id`` is the delivery event it comes from (unique: the webhook's id).
    """

    kind: NoticeKind
    delivery_id: int
    user_id: int
    at: datetime
    message: str
    event_id: int
    data: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """The public form (the live feed's ``notice`` data and the webhook's payload)."""
        return {
            "type": self.kind.value,
            "delivery_id": self.delivery_id,
            "at": self.at.isoformat(),
            "message": self.message,
            "data": dict(self.data),
        }


NOTICE_EVENTS = frozenset(
    {EventKind.CHECKPOINT, EventKind.DONE, EventKind.FAILED, EventKind.STALLED, EventKind.AT_RISK}
)
"""The event kinds that may give a notice (the feed looks their deliveries up)."""


def span(seconds: float) -> str:
    """ "40 s", "4 min", "1.5 h": a duration in words."""
    s = abs(seconds)
    if s < 90:
        return f"{round(s)} s"
    if s < 5400:
        return f"{round(s / 60)} min"
    return f"{s / 3600:.1f} h"


def notice_for(record: EventRecord, d: DeliveryBrief) -> Notice | None:
    """The notice ``record`` (an event of delivery ``d``) gives, or None."""
    kind = record.kind
    o = d.order

    def notice(k: NoticeKind, message: str, **data: Any) -> Notice:
        return Notice(k, d.id, o.user_id, record.at, f"#{d.id} {message}", record.id, data)

    if kind == EventKind.CHECKPOINT:
        if record.data.get("checkpoint") != 0 or o.from_room is None:
            return None
        return notice(
            NoticeKind.PICKED_UP,
            f"picked up in {o.from_room}, on its way to {o.to_room}",
            room=o.from_room,
        )
    if kind == EventKind.DONE:
        lateness = (record.at - o.deadline).total_seconds()
        how = f"late by {span(lateness)}" if lateness > 0 else f"on time by {span(lateness)}"
        return notice(
            NoticeKind.DELIVERED, f"delivered to {o.to_room}, {how}", lateness_s=round(lateness, 3)
        )
    if kind == EventKind.FAILED:
        reason = record.data.get("reason") or "no reason given"
        return notice(NoticeKind.FAILED, f"failed: {reason}", reason=reason)
    if kind == EventKind.STALLED:
        room = str(record.data.get("room") or o.to_room)
        waited = float(record.data.get("waited_s") or 0.0)
        return notice(
            NoticeKind.STALLED,
            f"is held up: the robot has waited {span(waited)} at {room}'s closed door",
            room=room,
            since=record.data.get("since"),
            waited_s=waited,
        )
    if kind == EventKind.AT_RISK:
        late_by = float(record.data.get("late_by_s") or 0.0)
        return notice(
            NoticeKind.AT_RISK,
            f"is at risk: the plan delivers it to {o.to_room} {span(late_by)} after its deadline",
            eta=record.data.get("eta"),
            late_by_s=late_by,
        )
    return None


__all__ = ["NOTICE_EVENTS", "DeliveryBrief", "Notice", "NoticeKind", "notice_for", "span"]
