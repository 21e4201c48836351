"""Cross-process wake-ups on PostgreSQL: LISTEN to what migration 0002 NOTIFYs.

A listener holds one dedicated asyncpg connection, calls ``on_change(table)`` for
every notification, and reconnects by itself (with back-off) when the connection
drops.  Notifications are hints: every consumer also polls, so a missed one only
costs latency.  On SQLite there is nothing to listen to and :func:`listen` returns
at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from typing import Any

import asyncpg
from sqlalchemy.engine import make_url

log = logging.getLogger("errand.notify")

CHANNEL = "errand_changes"


def asyncpg_dsn(url: str) -> str:
    """The plain ``postgresql://`` DSN asyncpg takes, from a SQLAlchemy URL."""
    return make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)


async def listen(
    url: str, on_change: Callable[[str], None], stop: asyncio.Event, *, retry_s: float = 1.0
) -> None:
    """Call ``on_change(table)`` for each notification until ``stop`` is set."""
    if make_url(url).get_backend_name() != "postgresql":
        return
    while not stop.is_set():
        conn: Any = None
        try:
            conn = await asyncpg.connect(asyncpg_dsn(url))

            def callback(_conn: object, _pid: int, _channel: str, payload: str) -> None:
                on_change(payload)

            await conn.add_listener(CHANNEL, callback)
            on_change("reconnected")  # anything may have happened while we were away
            while not stop.is_set() and not conn.is_closed():
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), timeout=retry_s)
        except (OSError, asyncpg.PostgresError, asyncpg.InterfaceError) as exc:
            log.warning("listening for changes failed (%s); retrying", exc)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=retry_s)
        finally:
            if conn is not None and not conn.is_closed():
                with contextlib.suppress(Exception):
                    await conn.close()
