"""The async engine(s) and session factories.

SQLite (the embedded default) gets WAL, a busy timeout, foreign keys, and write
transactions that take the database lock up front (``BEGIN IMMEDIATE``) so that
concurrent writers queue behind the lock instead of failing half-way with
"database is locked".  Reads go through a second engine whose transactions begin
deferred, so the dashboard's reads never wait for the robot's writes (WAL lets
them run side by side).  On PostgreSQL both are the same engine.  A SQLite file's
connections hand each statement to the driver's thread once, not four times
(:mod:`app.db.sqlite_driver`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import event
from sqlalchemy.engine import make_url
from sqlalchemy.ext.asyncio import (
    AsyncEngine,
    AsyncSession,
    async_sessionmaker,
    create_async_engine,
)

from app.db import json_text, sqlite_driver

SQLITE_BUSY_TIMEOUT_MS = 30_000


def redact(url: str) -> str:
    """The URL with any password hidden, for messages."""
    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return "<unparseable URL>"


def _install_sqlite_pragmas(engine: AsyncEngine, *, immediate: bool) -> None:
    @event.listens_for(engine.sync_engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Let SQLAlchemy, not the driver, decide when transactions begin.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()

    @event.listens_for(engine.sync_engine, "begin")
    def _on_begin(conn: Any) -> None:
        begin = "BEGIN IMMEDIATE" if immediate else "BEGIN"
        driver = conn.connection.driver_connection
        if isinstance(driver, sqlite_driver.FusedConnection):
            driver.begin_with_next(begin)  # sent with the transaction's first statement
        else:
            conn.exec_driver_sql(begin)


def _make_engine(url: str, *, immediate: bool, echo: bool = False) -> AsyncEngine:
    parsed = make_url(url)
    kwargs: dict[str, Any] = {"echo": echo}
    if parsed.get_backend_name() == "sqlite":
        database = parsed.database or ""
        if database and database != ":memory:":
            Path(database).parent.mkdir(parents=True, exist_ok=True)
        if database and database != ":memory:":
            # Many concurrent requests read at once (WAL lets them); the writer is one.
            kwargs.update(pool_size=32 if not immediate else 4, max_overflow=32)
            if not parsed.query:
                # One hand-off to the driver's thread a statement (app/db/sqlite_driver.py).
                path = str(Path(database).absolute())

                async def _connect() -> Any:
                    return await sqlite_driver.connect(path)

                kwargs["async_creator"] = _connect
        kwargs["json_serializer"] = json_text.dumps  # a snapshot's trail, faster
        engine = create_async_engine(url, **kwargs)
        _install_sqlite_pragmas(engine, immediate=immediate)
        return engine
    kwargs.update(pool_pre_ping=True, pool_size=10, max_overflow=20)
    return create_async_engine(url, **kwargs)


@dataclass
class Database:
    """The engines and session factories of one process.

    ``session`` opens write sessions (on SQLite, ``BEGIN IMMEDIATE``);
    ``read_session`` opens read-only sessions that never take the write lock.
    """

    url: str
    engine: AsyncEngine
    read_engine: AsyncEngine
    session: async_sessionmaker[AsyncSession]
    read_session: async_sessionmaker[AsyncSession]

    @property
    def is_sqlite(self) -> bool:
        return self.engine.dialect.name == "sqlite"

    @classmethod
    def connect(cls, url: str, *, echo: bool = False) -> Database:
        """Build the engines (no connection is made until first use)."""
        engine = _make_engine(url, immediate=True, echo=echo)
        read_engine = (
            _make_engine(url, immediate=False, echo=echo)
            if engine.dialect.name == "sqlite"
            else engine
        )
        return cls(
            url=url,
            engine=engine,
            read_engine=read_engine,
            session=async_sessionmaker(engine, expire_on_commit=False),
            read_session=async_sessionmaker(read_engine, expire_on_commit=False),
        )

    async def dispose(self) -> None:
        """Close every pooled connection."""
        await self.engine.dispose()
        if self.read_engine is not self.engine:
            await self.read_engine.dispose()
