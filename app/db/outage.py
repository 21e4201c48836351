"""Telling a database outage (wait and retry) from a bug (let it surface).

A worker loop that talks to the database for hours must ride out the database going
away for a moment — a restart, a failover, a dropped connection, a full pool, a lock
held too long — and must not hide a programming error behind the same retry.  Only
the errors below mean "the database is not there right now"; everything else is a bug
(or a constraint the code broke) and propagates.
"""

from __future__ import annotations

import sqlite3

from sqlalchemy import exc as sa

_OUTAGES: tuple[type[BaseException], ...] = (
    # The driver could not reach or keep the server, or the server refused for now
    # (SQLAlchemy wraps the driver's error: asyncpg's connection errors, sqlite3's
    # "database is locked" / "unable to open database file").
    sa.OperationalError,
    sa.InterfaceError,
    sa.DisconnectionError,
    # No connection came free from the pool in time.
    sa.TimeoutError,
    # Raised by a driver before SQLAlchemy could wrap it.
    sqlite3.OperationalError,
    ConnectionError,
    TimeoutError,
)


def is_outage(exc: BaseException) -> bool:
    """Whether ``exc`` says the database is unreachable or busy for now (retry later).

    ``True`` for connection, lock and timeout errors of the database drivers (wrapped
    or not) and for a connection SQLAlchemy has invalidated; ``False`` for everything
    else — integrity or programming errors of SQL, and every other exception, which
    are bugs to surface, not outages to wait out.
    """
    if isinstance(exc, sa.DBAPIError) and exc.connection_invalidated:
        return True
    if isinstance(exc, sa.DBAPIError) and isinstance(exc.orig, ConnectionError | TimeoutError):
        return True
    return isinstance(exc, _OUTAGES)
