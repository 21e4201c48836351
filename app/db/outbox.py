"""The webhook outbox's SQL: add a notice once, take the due ones, record each attempt.

A row is *taken* by moving its ``next_attempt_at`` forward by a lease with a conditional
update, so two processes sending from the same outbox never both send one row.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any, cast

from sqlalchemy import Table, select, update
from sqlalchemy.dialects import postgresql, sqlite

from app.db.engine import Database
from app.db.tables import WebhookOutboxRow

_OUTBOX = cast(Table, WebhookOutboxRow.__table__)


@dataclass(frozen=True, slots=True)
class OutboxItem:
    """A notice to send: ``event_id`` is its webhook id; ``attempts`` so far."""

    id: int
    event_id: int
    kind: str
    payload: dict[str, Any]
    created_at: datetime
    attempts: int


class SqlWebhookOutbox:
    """The outbox table on a :class:`~app.db.engine.Database`."""

    def __init__(self, db: Database) -> None:
        self._db = db

    async def add(self, event_id: int, kind: str, payload: dict[str, Any], now: datetime) -> bool:
        """Queue a notice for sending now; False when it is already there (another
        process saw the same event)."""
        values = {
            "event_id": event_id,
            "kind": kind,
            "payload": payload,
            "created_at": now,
            "next_attempt_at": now,
            "attempts": 0,
        }
        dialect = postgresql if self._db.engine.dialect.name == "postgresql" else sqlite
        statement = dialect.insert(_OUTBOX).values(**values).on_conflict_do_nothing()
        async with self._db.session.begin() as session:
            result = await session.execute(statement)
        return bool(getattr(result, "rowcount", 0))

    async def take_due(self, now: datetime, lease: timedelta, limit: int = 20) -> list[OutboxItem]:
        """Rows due at ``now``, each taken for ``lease`` (not due again before it ends)."""
        async with self._db.read_session() as session:
            rows = (
                await session.scalars(
                    select(WebhookOutboxRow)
                    .where(WebhookOutboxRow.next_attempt_at <= now)
                    .order_by(WebhookOutboxRow.next_attempt_at, WebhookOutboxRow.id)
                    .limit(limit)
                )
            ).all()
            due = [(r.id, r.next_attempt_at, self._item(r)) for r in rows]
        taken: list[OutboxItem] = []
        for row_id, was, item in due:
            async with self._db.session.begin() as session:
                result = await session.execute(
                    update(WebhookOutboxRow)
                    .where(WebhookOutboxRow.id == row_id, WebhookOutboxRow.next_attempt_at == was)
                    .values(next_attempt_at=now + lease)
                )
            if getattr(result, "rowcount", 0):
                taken.append(item)
        return taken

    async def delivered(self, item: OutboxItem, now: datetime) -> None:
        """The receiver answered 2xx: never again."""
        await self._set(
            item,
            attempts=item.attempts + 1,
            delivered_at=now,
            next_attempt_at=None,
            last_error=None,
        )

    async def failed(self, item: OutboxItem, error: str, retry_at: datetime | None) -> None:
        """An attempt failed; try again at ``retry_at`` (None: given up)."""
        await self._set(
            item, attempts=item.attempts + 1, next_attempt_at=retry_at, last_error=error[:200]
        )

    async def items(self) -> list[tuple[OutboxItem, datetime | None, datetime | None, str | None]]:
        """Every row with its next attempt, delivery time and last error (for tests, ops)."""
        async with self._db.read_session() as session:
            rows = (
                await session.scalars(select(WebhookOutboxRow).order_by(WebhookOutboxRow.id))
            ).all()
            return [(self._item(r), r.next_attempt_at, r.delivered_at, r.last_error) for r in rows]

    async def _set(self, item: OutboxItem, **values: Any) -> None:
        async with self._db.session.begin() as session:
            await session.execute(
                update(WebhookOutboxRow).where(WebhookOutboxRow.id == item.id).values(**values)
            )

    @staticmethod
    def _item(r: WebhookOutboxRow) -> OutboxItem:
        return OutboxItem(r.id, r.event_id, r.kind, dict(r.payload), r.created_at, r.attempts)
