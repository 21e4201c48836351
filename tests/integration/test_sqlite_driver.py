"""The SQLite engine's connections: one hand-off to the driver's thread a statement,
none for the pool's rollback after a commit, and SQLite's own answers and errors."""

from __future__ import annotations

import sqlite3
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import aiosqlite
import pytest
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError, OperationalError

from app.db.engine import Database
from app.db.sqlite_driver import FusedConnection


@pytest.fixture
async def database(tmp_path: Path) -> AsyncIterator[Database]:
    db = Database.connect(f"sqlite+aiosqlite:///{tmp_path / 'driver.db'}")
    async with db.engine.begin() as conn:
        await conn.execute(text("CREATE TABLE t (id INTEGER PRIMARY KEY, name TEXT UNIQUE)"))
    yield db
    await db.dispose()


@pytest.fixture
def hand_offs(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[str]]:
    """The name of every function handed to a connection's thread."""
    seen: list[str] = []
    original = aiosqlite.Connection._execute

    async def counted(self: aiosqlite.Connection, fn: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(getattr(fn, "__name__", repr(fn)))
        return await original(self, fn, *args, **kwargs)

    monkeypatch.setattr(aiosqlite.Connection, "_execute", counted)
    yield seen


async def test_engines_use_the_fused_connection(database: Database) -> None:
    for engine in (database.engine, database.read_engine):
        async with engine.connect() as conn:
            raw = await conn.get_raw_connection()
            assert isinstance(raw.driver_connection, FusedConnection)


async def test_a_write_transaction_is_three_hand_offs(
    database: Database, hand_offs: list[str]
) -> None:
    async with database.engine.connect():  # the pool's first connection, made now
        pass
    hand_offs.clear()
    async with database.session() as session, session.begin():
        await session.execute(text("INSERT INTO t (name) VALUES ('a'), ('b')"))
        rows = (await session.execute(text("SELECT name FROM t ORDER BY name"))).all()
    assert [r.name for r in rows] == ["a", "b"]
    # BEGIN IMMEDIATE with the INSERT, the SELECT with its rows, the COMMIT; no ROLLBACK
    # when the connection goes back to the pool (aiosqlite's own cursors: 12).
    assert len(hand_offs) == 3
    assert hand_offs.count("commit") == 1
    assert "rollback" not in hand_offs


async def test_a_transaction_that_runs_nothing_hands_off_nothing(
    database: Database, hand_offs: list[str]
) -> None:
    async with database.engine.connect():
        pass
    hand_offs.clear()
    async with database.session() as session, session.begin():
        await session.connection()  # begun, no statement
    assert hand_offs == []


async def test_a_write_transaction_holds_the_lock_from_its_first_read(
    database: Database, tmp_path: Path
) -> None:
    other = sqlite3.connect(tmp_path / "driver.db", timeout=0, isolation_level=None)
    try:
        async with database.session() as session, session.begin():
            await session.execute(text("SELECT count(*) FROM t"))
            with pytest.raises(sqlite3.OperationalError, match="locked"):
                other.execute("BEGIN IMMEDIATE")
        async with database.read_session() as session, session.begin():
            await session.execute(text("SELECT count(*) FROM t"))
            other.execute("BEGIN IMMEDIATE")  # a read transaction takes no write lock
            other.execute("ROLLBACK")
    finally:
        other.close()


async def test_an_open_transaction_is_still_rolled_back(database: Database) -> None:
    async with database.engine.connect() as conn:
        await conn.execute(text("INSERT INTO t (name) VALUES ('kept?')"))
        raw = await conn.get_raw_connection()
        assert raw.driver_connection._conn.in_transaction
        # leaving without a commit: the pool's reset rolls the insert back
    async with database.read_engine.connect() as conn:
        assert (await conn.execute(text("SELECT count(*) FROM t"))).scalar_one() == 0


async def test_rows_counts_and_errors_are_sqlite_s(database: Database) -> None:
    async with database.engine.begin() as conn:
        result = await conn.execute(text("INSERT INTO t (name) VALUES ('x')"))
        assert result.lastrowid == 1
        result = await conn.execute(text("UPDATE t SET name = name || '!' WHERE id >= 1"))
        assert result.rowcount == 1
        assert (await conn.execute(text("SELECT name FROM t"))).scalar_one() == "x!"
    with pytest.raises(IntegrityError):
        async with database.engine.begin() as conn:
            await conn.execute(text("INSERT INTO t (name) VALUES ('x!')"))
    with pytest.raises(OperationalError):
        async with database.engine.begin() as conn:
            await conn.execute(text("SELECT nothing FROM nowhere"))
    async with database.read_engine.connect() as conn:
        assert (await conn.execute(text("SELECT count(*) FROM t"))).scalar_one() == 1
