"""A robot held up at a closed door: the event its delivery's history records.

The worker measures the wait (on the planner's clock); once it passes the stall notice
time it calls :func:`record_stall`, once per wait.  The event is what the owner and the
operators are told about (:mod:`app.scheduler.notices`).
"""

from __future__ import annotations

from datetime import datetime

from app.scheduler.model import EventKind, NewEvent
from app.scheduler.ports import QueueStore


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
            "room": room or d.to_room,
            "since": since.isoformat(),
            "waited_s": round((now - since).total_seconds(), 3),
        }
        await unit.append_events(
            [NewEvent(delivery_id, EventKind.STALLED, now, data, robot_id=robot_id)]
        )
    return True


__all__ = ["record_stall"]
