"""Which errors the robot worker waits out as a database outage, and which it surfaces."""

from __future__ import annotations

import sqlite3

import pytest
from sqlalchemy import exc

from app.db.outage import is_outage

OUTAGES = [
    exc.OperationalError("SELECT 1", {}, sqlite3.OperationalError("database is locked")),
    exc.OperationalError("connect", {}, ConnectionRefusedError(111, "Connection refused")),
    exc.InterfaceError("SELECT 1", {}, Exception("connection is closed")),
    exc.DBAPIError("SELECT 1", {}, Exception("server closed"), connection_invalidated=True),
    exc.TimeoutError("QueuePool limit of size 5 overflow 10 reached"),
    exc.DisconnectionError("connection dropped"),
    ConnectionResetError(104, "Connection reset by peer"),
    TimeoutError("no answer"),
    sqlite3.OperationalError("unable to open database file"),
]
BUGS = [
    exc.IntegrityError("INSERT", {}, sqlite3.IntegrityError("UNIQUE constraint failed")),
    exc.ProgrammingError("SELEC 1", {}, Exception("syntax error")),
    exc.DataError("INSERT", {}, Exception("value too long")),
    exc.DBAPIError("SELECT 1", {}, Exception("something else")),
    ValueError("bad value"),
    KeyError("missing"),
    TypeError("wrong type"),
    RuntimeError("anything else"),
]


@pytest.mark.parametrize("error", OUTAGES, ids=lambda e: type(e).__name__)
def test_connection_lock_and_timeout_errors_are_outages(error: BaseException) -> None:
    assert is_outage(error)


@pytest.mark.parametrize("error", BUGS, ids=lambda e: type(e).__name__)
def test_everything_else_is_a_bug(error: BaseException) -> None:
    assert not is_outage(error)
