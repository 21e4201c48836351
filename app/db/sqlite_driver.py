"""SQLite connections for the async engine with one hand-off to the driver's thread a
statement.

``aiosqlite`` runs each SQLite connection in a thread of its own, and every call on a
cursor is a hand-off to that thread and back through the event loop: SQLAlchemy's
adapter makes four for a statement (open a cursor, execute, fetch the rows, close),
three for the ``BEGIN IMMEDIATE`` of a write transaction, and one for the pool's
``ROLLBACK`` when a connection goes back after its commit.  A hand-off costs about
45 µs of wall time and 20 µs of CPU on an idle machine (two thread switches), far
more than the statement itself (about 1 µs), and far more again on a loaded one.

:class:`FusedConnection` is an ``aiosqlite.Connection`` whose cursors run a statement
and fetch all its rows in one hand-off, and whose ``rollback`` does not hand off when
no transaction is open.  A transaction's ``BEGIN IMMEDIATE`` goes with its first
statement (:meth:`FusedConnection.begin_with_next`, called by the engine's ``begin``
hook; SQLAlchemy begins a transaction just before its first statement anyway, so an
error taking the lock still comes from that statement's ``execute``).  The statements,
their order, the transactions and the errors are those of ``aiosqlite``: only the
number of trips to the thread changes.  Results
are fetched whole as the statement runs, as SQLAlchemy's adapter already did for
every cursor but a server-side one (which the application does not use; it still
works, from the fetched rows).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable, Sequence
from typing import Any

import aiosqlite

_Outcome = tuple[Any, int, int | None, list[Any]]


def _run(db: sqlite3.Connection, begin: str | None, sql: str, parameters: Any) -> _Outcome:
    """In the driver's thread: the transaction's ``begin`` if it is the first statement,
    the statement, its rows, and its cursor closed."""
    if begin is not None:
        db.execute(begin).close()
    cursor = db.cursor()
    try:
        cursor.execute(sql, parameters)
        rows = cursor.fetchall() if cursor.description else []
        return cursor.description, cursor.rowcount, cursor.lastrowid, rows
    finally:
        cursor.close()


def _run_many(
    db: sqlite3.Connection, begin: str | None, sql: str, parameters: Iterable[Any]
) -> _Outcome:
    if begin is not None:
        db.execute(begin).close()
    cursor = db.cursor()
    try:
        cursor.executemany(sql, parameters)
        return cursor.description, cursor.rowcount, cursor.lastrowid, []
    finally:
        cursor.close()


class FusedCursor:
    """The part of ``aiosqlite.Cursor`` SQLAlchemy's adapter uses, one hand-off a
    statement (its rows come back with it)."""

    def __init__(self, connection: FusedConnection) -> None:
        self._connection = connection
        self.description: Any = None
        self.rowcount = -1
        self.lastrowid: int | None = None
        self.arraysize = 1
        self._rows: list[Any] = []

    async def __aenter__(self) -> FusedCursor:
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    def _took(self, outcome: _Outcome) -> FusedCursor:
        self.description, self.rowcount, self.lastrowid, self._rows = outcome
        return self

    async def execute(self, sql: str, parameters: Any = ()) -> FusedCursor:
        return self._took(await self._connection.run(_run, sql, parameters))

    async def executemany(self, sql: str, parameters: Iterable[Any]) -> FusedCursor:
        return self._took(await self._connection.run(_run_many, sql, parameters))

    async def fetchall(self) -> list[Any]:
        rows, self._rows = self._rows, []
        return rows

    async def fetchone(self) -> Any:
        return self._rows.pop(0) if self._rows else None

    async def fetchmany(self, size: int | None = None) -> Sequence[Any]:
        n = self.arraysize if size is None else size
        rows, self._rows = self._rows[:n], self._rows[n:]
        return rows

    async def close(self) -> None:
        self._rows = []  # the SQLite cursor was closed in the thread already

    async def nextset(self) -> None:
        return None

    async def setinputsizes(self, *_sizes: Any) -> None:
        return None


class FusedConnection(aiosqlite.Connection):
    """An ``aiosqlite`` connection with :class:`FusedCursor` cursors."""

    _begin: str | None = None

    def cursor(self) -> FusedCursor:  # type: ignore[override]
        return FusedCursor(self)

    def begin_with_next(self, sql: str) -> None:
        """Begin a transaction with ``sql`` (``BEGIN IMMEDIATE``) in the hand-off of its
        first statement; a transaction that runs none begins and commits nothing."""
        self._begin = sql

    _in_flight = 0
    """Hand-offs sent and not yet answered (one, unless a caller was cancelled)."""

    async def run(self, fn: Any, sql: str, parameters: Any) -> _Outcome:
        """``fn(sqlite_connection, begin, sql, parameters)`` in the driver's thread."""
        begin, self._begin = self._begin, None
        self._in_flight += 1
        try:
            return await self._execute(fn, self._conn, begin, sql, parameters)  # type: ignore[no-untyped-call,no-any-return]
        finally:
            self._in_flight -= 1

    async def commit(self) -> None:
        if self._begin is not None:  # begun but nothing run: nothing to commit
            self._begin = None
            return
        await super().commit()

    async def rollback(self) -> None:
        self._begin = None
        # The pool rolls back every connection it takes back, most of them just after
        # their commit.  ``in_transaction`` is SQLite's own flag (no I/O), and between
        # two hand-offs the thread does nothing with this connection; with one still
        # under way (its caller cancelled), the rollback queues behind it as before.
        db = self._connection
        if db is not None and self._in_flight == 0 and not db.in_transaction:
            return
        await super().rollback()


def connect(database: str) -> FusedConnection:
    """A connection to the SQLite file ``database`` (await it), as the dialect's own
    would be made: ``sqlite3.connect(database, check_same_thread=False)``."""
    connection = FusedConnection(
        lambda: sqlite3.connect(database, check_same_thread=False), iter_chunk_size=64
    )
    connection._thread.daemon = True  # as SQLAlchemy does for aiosqlite's thread
    return connection
