"""The engine settings that keep SQLite safe under concurrent writers."""

from __future__ import annotations

import asyncio

import pytest
from sqlalchemy import func, select, text

from app.core.clock import ManualClock
from app.core.roles import Role
from app.db.engine import Database
from app.db.tables import UserRow


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_sqlite_connection_settings(db: Database, backend: str) -> None:
    async with db.engine.connect() as conn:
        journal = (await conn.execute(text("PRAGMA journal_mode"))).scalar_one()
        fks = (await conn.execute(text("PRAGMA foreign_keys"))).scalar_one()
        busy = (await conn.execute(text("PRAGMA busy_timeout"))).scalar_one()
    assert (journal, fks, busy) == ("wal", 1, 30_000)


async def test_concurrent_writers_all_succeed(db: Database, clock: ManualClock) -> None:
    """40 writers, each read-then-write in its own transaction: none fails, none is lost."""

    async def writer(i: int) -> None:
        async with db.session.begin() as session:
            # read first, then write: without BEGIN IMMEDIATE, SQLite would refuse the
            # upgrade from reader to writer of all but one concurrent transaction
            await session.scalar(select(func.count()).select_from(UserRow))
            session.add(
                UserRow(
                    username=f"user{i}",
                    password_hash="x",
                    role=Role.MEMBER,
                    is_active=True,
                    created_at=clock.now(),
                )
            )

    await asyncio.gather(*(writer(i) for i in range(40)))
    async with db.read_session() as session:
        count = await session.scalar(select(func.count()).select_from(UserRow))
    assert count == 40


async def test_foreign_keys_are_enforced(db: Database, clock: ManualClock) -> None:
    from sqlalchemy.exc import IntegrityError

    from app.db.tables import TokenRow

    with pytest.raises(IntegrityError):
        async with db.session.begin() as session:
            session.add(
                TokenRow(
                    user_id=999, token_hash="h", created_at=clock.now(), expires_at=clock.now()
                )
            )
