"""Small reads the live feed needs: what notices need of a delivery, the newest event id."""

from __future__ import annotations

from sqlalchemy import func, select

from app.db.engine import Database
from app.db.queue_repository import ORDER_COLUMNS
from app.db.tables import DeliveryEventRow, DeliveryRow
from app.scheduler.model import Order
from app.scheduler.notices import DeliveryBrief


async def briefs(db: Database, delivery_ids: set[int]) -> dict[int, DeliveryBrief]:
    """What the notices need of each delivery (its order: owner, rooms, deadline)."""
    async with db.read_session() as session:
        rows = await session.execute(
            select(DeliveryRow.id, *(getattr(DeliveryRow, name) for name in ORDER_COLUMNS)).where(
                DeliveryRow.id.in_(delivery_ids)
            )
        )
        return {int(r[0]): DeliveryBrief(int(r[0]), Order(*r[1:])) for r in rows}


async def latest_event_id(db: Database) -> int:
    """The id of the newest delivery event (0 when there is none)."""
    async with db.read_session() as session:
        value = await session.scalar(select(func.max(DeliveryEventRow.id)))
        return int(value or 0)
