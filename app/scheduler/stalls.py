"""A robot held up at a closed door: the event its delivery's history records.

The worker measures the wait (on the planner's clock); once it passes the stall notice
time it calls :func:`record_stall`, once per wait.  The event is what the owner and the
operators are told about (:mod:`app.scheduler.notices`).

Past the door wait time (``ERRAND_DOOR_WAIT_S``) a robot that carries nothing sets the
delivery aside (:meth:`~app.scheduler.model.Delivery.set_aside`, a ``set_aside``
event): it goes back to the queue and is not claimed while that door stays closed
(:func:`set_aside_room` over its events and the office's door states).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable
from datetime import datetime

from app.scheduler.model import EventKind, EventRecord, NewEvent
from app.scheduler.ports import QueueStore

TAKEN_UP = frozenset(
    {EventKind.CLAIMED, EventKind.TAKEN_OVER, EventKind.RESUMED, EventKind.SWITCHED_IN}
)
"""Event kinds after which a delivery set aside is being worked on again."""
SET_ASIDE_KINDS = frozenset({EventKind.SET_ASIDE, *TAKEN_UP})
"""The event kinds :func:`set_aside_room` reads."""


def set_aside_room(events: Iterable[EventRecord], closed: Collection[str]) -> str | None:
    """The closed door's room a delivery waits on: its latest ``set_aside`` event (of
    ``events``, oldest first), when nothing took it up since and that room's door is
    among ``closed``; else None (claimable)."""
    room: str | None = None
    for record in events:
        if record.kind == EventKind.SET_ASIDE:
            found = record.data.get("room")
            room = found if isinstance(found, str) else None
        elif record.kind in TAKEN_UP:
            room = None
    return room if room is not None and room in closed else None


async def record_stall(
    store: QueueStore,
    robot_id: str,
    delivery_id: int,
    room: str | None,
    since: datetime,
    now: datetime,
) -> bool:
    """Append a ``stalled`` event to the delivery the robot holds; False (nothing
    written) when the robot no longer holds it or it is finished."""
    async with store.transaction() as unit:
        d = await unit.get_delivery(delivery_id)
        if d is None or d.status.is_terminal or d.robot_id != robot_id:
            return False
        data = {
            "room": room or d.order.to_room,
            "since": since.isoformat(),
            "waited_s": round((now - since).total_seconds(), 3),
        }
        await unit.append_events(
            [NewEvent(delivery_id, EventKind.STALLED, now, data, robot_id=robot_id)]
        )
    return True


__all__ = ["SET_ASIDE_KINDS", "TAKEN_UP", "record_stall", "set_aside_room"]
