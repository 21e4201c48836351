"""Alembic, driven from code: upgrade, downgrade, and "is the schema at head?"."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.script import ScriptDirectory
from sqlalchemy import text
from sqlalchemy.engine import make_url
from sqlalchemy.ext.asyncio import AsyncEngine


def _find_migrations() -> Path:
    # From a checkout (editable install) the folder sits beside app/; an installed copy
    # (the container image) runs from the project folder.
    beside = Path(__file__).resolve().parents[2] / "migrations"
    return beside if beside.is_dir() else Path.cwd() / "migrations"


MIGRATIONS_DIR = _find_migrations()


def alembic_config(url: str) -> Config:
    """An Alembic config for ``url`` that does not depend on the working directory."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    config.attributes["configure_logging"] = False
    return config


def ensure_sqlite_dir(url: str) -> None:
    """Create the folder a SQLite file URL points into (SQLite creates only the file)."""
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)


def _blocking(function: Callable[[], None]) -> None:
    """Run ``function`` here, or in a helper thread when an event loop is running here.

    The Alembic environment runs its own event loop (``asyncio.run``), which cannot
    start inside a running one; a thread gives it a loop of its own.
    """
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        function()
        return
    errors: list[BaseException] = []

    def target() -> None:
        try:
            function()
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=target, name="alembic")
    thread.start()
    thread.join()
    if errors:
        raise errors[0]


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate ``url`` up to ``revision`` (blocking; safe to call inside asyncio)."""
    ensure_sqlite_dir(url)
    _blocking(lambda: command.upgrade(alembic_config(url), revision))


def downgrade(url: str, revision: str = "base") -> None:
    """Migrate ``url`` down to ``revision`` (blocking; safe to call inside asyncio)."""
    _blocking(lambda: command.downgrade(alembic_config(url), revision))


def head_revision() -> str:
    """The newest revision in ``migrations/``."""
    head = ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()
    if head is None:
        raise RuntimeError(f"no migrations found in {MIGRATIONS_DIR}")
    return head


async def current_revision(engine: AsyncEngine) -> str | None:
    """The revision the database is at, or None when it was never migrated."""
    async with engine.connect() as conn:
        has_table = await conn.run_sync(
            lambda sync_conn: sync_conn.dialect.has_table(sync_conn, "alembic_version")
        )
        if not has_table:
            return None
        row = (await conn.execute(text("SELECT version_num FROM alembic_version"))).first()
        return None if row is None else str(row[0])
