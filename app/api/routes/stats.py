"""``GET /api/stats``: how punctual, how fast, how busy, between which rooms, in a window."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, Query
from pydantic import BaseModel, Field

from app.api.deps import ContainerDep, CurrentUser
from app.api.errors import responses
from app.api.schemas import Rfc3339
from app.db.figures import window_records
from app.scheduler.stats import compute, resolve_window

router = APIRouter(prefix="/api", tags=["stats"])


class RobotSharePublic(BaseModel):
    robot_id: str
    working: float = Field(description="share of the known time spent working (0–1)")
    waiting: float = Field(description="… waiting (at a closed door, or paused by Wait)")
    parked: float = Field(description="… parked with nothing to do")
    known_s: float = Field(description="seconds of the window the robot's status is known")


class RoomPairPublic(BaseModel):
    from_room: str | None
    to_room: str
    count: int


class StatsPublic(BaseModel):
    """Figures over the deliveries submitted in ``[since, until)``."""

    since: datetime
    until: datetime
    submitted: int
    delivered: int
    failed: int
    cancelled: int
    on_time_rate: float | None = Field(description="delivered by the deadline / delivered")
    median_delivery_s: float | None = Field(description="submission to delivery, median")
    p90_delivery_s: float | None = Field(description="submission to delivery, 90th percentile")
    deliveries_per_hour: float
    robots: list[RobotSharePublic]
    room_pairs: list[RoomPairPublic] = Field(description="most frequent first")


@router.get("/stats", response_model=StatsPublic, responses=responses(401, 422))
async def stats(
    user: CurrentUser,
    container: ContainerDep,
    since: Annotated[Rfc3339 | None, Query(description="RFC 3339; default: until − 24 h")] = None,
    until: Annotated[Rfc3339 | None, Query(description="RFC 3339; default: now")] = None,
) -> StatsPublic:
    """Statistics of the deliveries submitted in the window (everyone's: no notes, no names)."""
    start, end = resolve_window(since, until, container.clock.now())
    deliveries, changes = await window_records(container.db, start, end)
    s = compute(deliveries, changes, start, end)
    return StatsPublic(
        since=s.since,
        until=s.until,
        submitted=s.submitted,
        delivered=s.delivered,
        failed=s.failed,
        cancelled=s.cancelled,
        on_time_rate=s.on_time_rate,
        median_delivery_s=s.median_delivery_s,
        p90_delivery_s=s.p90_delivery_s,
        deliveries_per_hour=s.deliveries_per_hour,
        robots=[
            RobotSharePublic(
                robot_id=r.robot_id,
                working=r.working,
                waiting=r.waiting,
                parked=r.parked,
                known_s=r.known_s,
            )
            for r in s.robots
        ],
        room_pairs=[
            RoomPairPublic(from_room=a or None, to_room=b, count=n) for a, b, n in s.room_pairs
        ],
    )
