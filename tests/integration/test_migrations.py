"""The migrations build exactly the schema the models describe, and undo it."""

from __future__ import annotations

import asyncio

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, select
from sqlalchemy.engine import Connection
from sqlalchemy.ext.asyncio import create_async_engine

from app.db import migrate
from app.db.tables import Base, LibraryEntryRow

# SQLite cannot reflect the lower(username) index, so there it is left out of the
# comparison (PostgreSQL compares it); the test of case-insensitive names covers it.
pytestmark = [
    pytest.mark.filterwarnings("ignore:Skipped unsupported reflection of expression-based index"),
    pytest.mark.filterwarnings("ignore:autogenerate skipping metadata-specified expression-based"),
]

EXPECTED_TABLES = {
    "alembic_version",
    "users",
    "tokens",
    "robots",
    "deliveries",
    "delivery_events",
    "library_entries",
    "travel_costs",
    "door_states",
    "runtime_settings",
    "stream_tickets",
    "world_checkpoints",
    "webhook_outbox",
    "robot_status_log",
}


def _diff(connection: Connection) -> list[object]:
    context = MigrationContext.configure(connection, opts={"compare_type": True})
    return list(compare_metadata(context, Base.metadata))


def _tables(connection: Connection) -> set[str]:
    return set(inspect(connection).get_table_names())


async def _inspect(url: str) -> tuple[set[str], list[object], list[tuple[str, int]]]:
    engine = create_async_engine(url)
    try:
        async with engine.connect() as conn:
            tables = await conn.run_sync(_tables)
            diff = await conn.run_sync(_diff) if "users" in tables else []
            library: list[tuple[str, int]] = []
            if "library_entries" in tables:
                rows = await conn.execute(
                    select(LibraryEntryRow.command, LibraryEntryRow.version).order_by(
                        LibraryEntryRow.command
                    )
                )
                library = [(r[0], r[1]) for r in rows]
        return tables, diff, library
    finally:
        await engine.dispose()


def test_upgrade_matches_models_then_downgrade_empties(empty_database_url: str) -> None:
    migrate.upgrade(empty_database_url)
    tables, diff, library = asyncio.run(_inspect(empty_database_url))
    assert tables == EXPECTED_TABLES
    assert diff == [], f"models and migrations drift: {diff}"
    assert library == [("deliver", 1), ("go", 1)]

    revision = asyncio.run(_revision(empty_database_url))
    assert revision == migrate.head_revision()

    migrate.downgrade(empty_database_url)
    tables, _, _ = asyncio.run(_inspect(empty_database_url))
    assert tables == {"alembic_version"}


def test_upgrade_twice_is_idempotent(empty_database_url: str) -> None:
    migrate.upgrade(empty_database_url)
    migrate.upgrade(empty_database_url)
    tables, diff, _ = asyncio.run(_inspect(empty_database_url))
    assert tables == EXPECTED_TABLES and diff == []


async def _revision(url: str) -> str | None:
    engine = create_async_engine(url)
    try:
        return await migrate.current_revision(engine)
    finally:
        await engine.dispose()
