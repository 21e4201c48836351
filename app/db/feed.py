"""Small reads the live feed needs: who owns which delivery, and the newest event id."""

from __future__ import annotations

from sqlalchemy import func, select

from app.db.engine import Database
from app.db.tables import DeliveryEventRow, DeliveryRow


async def owners(db: Database, delivery_ids: set[int]) -> dict[int, int]:
    """The owner (user id) of each delivery id."""
    async with db.read_session() as session:
        rows = await session.execute(
            select(DeliveryRow.id, DeliveryRow.user_id).where(DeliveryRow.id.in_(delivery_ids))
        )
        return {int(r[0]): int(r[1]) for r in rows}


async def latest_event_id(db: Database) -> int:
    """The id of the newest delivery event (0 when there is none)."""
    async with db.read_session() as session:
        value = await session.scalar(select(func.max(DeliveryEventRow.id)))
        return int(value or 0)
