"""Counts and records over the deliveries and robot status tables: operators' metrics
and the statistics of a time window."""

from __future__ import annotations

from collections.abc import Collection
from datetime import datetime

from sqlalchemy import func, select

from app.db.engine import Database
from app.db.queue_repository import set_aside_at_closed_doors
from app.db.tables import DeliveryRow, RobotStatusRow
from app.scheduler.stats import DeliveryRecord, StatusChange


async def delivery_counts(db: Database) -> tuple[dict[str, int], int, int]:
    """Deliveries by status, how many were delivered, and how many of those on time."""
    async with db.read_session() as session:
        rows = await session.execute(
            select(DeliveryRow.status, DeliveryRow.late, func.count()).group_by(
                DeliveryRow.status, DeliveryRow.late
            )
        )
        by_status: dict[str, int] = {}
        delivered = on_time = 0
        for status, late, count in rows:
            key = str(getattr(status, "value", status))
            by_status[key] = by_status.get(key, 0) + int(count)
            if key == "done":
                delivered += int(count)
                on_time += 0 if late else int(count)
    return by_status, delivered, on_time


async def window_records(
    db: Database, since: datetime, until: datetime
) -> tuple[list[DeliveryRecord], list[StatusChange]]:
    """Deliveries submitted in ``[since, until)``, and the robots' status changes that
    tell their state in it (the last change before ``since`` of each robot included)."""
    async with db.read_session() as session:
        rows = await session.execute(
            select(
                DeliveryRow.from_room,
                DeliveryRow.to_room,
                DeliveryRow.created_at,
                DeliveryRow.deadline,
                DeliveryRow.status,
                DeliveryRow.finished_at,
                DeliveryRow.late,
            ).where(DeliveryRow.created_at >= since, DeliveryRow.created_at < until)
        )
        deliveries = [
            DeliveryRecord(a, b, c, d, str(getattr(s, "value", s)), f, bool(late))
            for a, b, c, d, s, f, late in rows
        ]
        before = (
            select(RobotStatusRow.robot_id, func.max(RobotStatusRow.at).label("at"))
            .where(RobotStatusRow.at < since)
            .group_by(RobotStatusRow.robot_id)
            .subquery()
        )
        starts = await session.execute(
            select(RobotStatusRow.robot_id, RobotStatusRow.status, RobotStatusRow.at).join(
                before,
                (RobotStatusRow.robot_id == before.c.robot_id) & (RobotStatusRow.at == before.c.at),
            )
        )
        inside = await session.execute(
            select(RobotStatusRow.robot_id, RobotStatusRow.status, RobotStatusRow.at).where(
                RobotStatusRow.at >= since, RobotStatusRow.at < until
            )
        )
        changes = [StatusChange(r, s, at) for r, s, at in [*starts, *inside]]
    return deliveries, changes


async def door_waits(db: Database) -> dict[str, datetime]:
    """Since when each robot now waiting at a closed door has waited (its latest status
    change, when that is ``waiting_at_door``)."""
    async with db.read_session() as session:
        latest = (
            select(RobotStatusRow.robot_id, func.max(RobotStatusRow.id).label("id"))
            .group_by(RobotStatusRow.robot_id)
            .subquery()
        )
        rows = await session.execute(
            select(RobotStatusRow.robot_id, RobotStatusRow.status, RobotStatusRow.at).join(
                latest, RobotStatusRow.id == latest.c.id
            )
        )
        return {r: at for r, status, at in rows if status == "waiting_at_door"}


async def set_aside_rooms(db: Database, ids: Collection[int]) -> dict[int, str]:
    """Of ``ids``, the deliveries set aside at a door that is still closed, by room."""
    async with db.read_session() as session:
        return await set_aside_at_closed_doors(session, ids)
