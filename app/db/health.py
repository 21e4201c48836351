"""Is the database reachable, and is its schema the one this code expects?"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import text

from app.db import migrate
from app.db.engine import Database, redact


@dataclass(frozen=True, slots=True)
class DatabaseHealth:
    """The answer of :func:`check_database`."""

    reachable: bool
    revision: str | None
    head: str
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.reachable and self.revision == self.head


def describe_error(url: str, exc: BaseException) -> str:
    """One line saying why the database at ``url`` cannot be used."""
    reason = str(getattr(exc, "orig", None) or exc).strip().splitlines()
    first = reason[0] if reason else type(exc).__name__
    return f"cannot use the database at {redact(url)}: {type(exc).__name__}: {first}"


async def check_database(db: Database) -> DatabaseHealth:
    """Connect, run ``SELECT 1`` and read the migration revision; never raises."""
    head = migrate.head_revision()
    try:
        async with db.read_engine.connect() as conn:
            await conn.execute(text("SELECT 1"))
        revision = await migrate.current_revision(db.read_engine)
    except Exception as exc:
        return DatabaseHealth(False, None, head, describe_error(db.url, exc))
    return DatabaseHealth(True, revision, head)
