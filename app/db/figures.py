"""Counts over the deliveries table for operators' metrics (one grouped query each)."""

from __future__ import annotations

from sqlalchemy import func, select

from app.db.engine import Database
from app.db.tables import DeliveryRow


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
