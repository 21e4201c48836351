"""``GET /api/queue`` answers, built once per queue version and shared by every viewer.

Only the API uses this cache, so it lives here; ``create_app`` gives each application
its own (``app.state.queue_cache``).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Protocol


class QueueAnswers(Protocol):
    """One version of the queue, ready to be answered to any viewer."""

    def for_viewer(self, user_id: int) -> bytes:
        """The serialised answer as ``user_id`` sees it."""
        ...


class QueueCache:
    """``GET /api/queue`` answers for one queue version.

    The part every viewer shares (the ranked queue, the owners' names) is built once
    per version, with single flight: while one request builds it, the others wait for
    that build instead of repeating it.  Each viewer's bytes are then derived from it.

    The version itself is read with :meth:`latest`, which lets concurrent requests
    share one read of the database, but only a read that began after they arrived,
    so an answer never predates the request asking for it.
    """

    def __init__(self) -> None:
        self.version: tuple[int, int] = (-1, -1)
        self._answers: asyncio.Future[QueueAnswers] | None = None
        self._read: asyncio.Task[int] | None = None
        self._reads_started = 0  # the number of ``_read``, the latest read

    async def latest(self, read: Callable[[], Awaitable[int]]) -> int:
        """``read()``'s answer from a call that began after this one was made."""
        ticket = self._reads_started
        while True:
            task = self._read
            if task is None or task.done():
                self._reads_started += 1
                task = self._read = asyncio.create_task(_call(read))
                return await asyncio.shield(task)
            if self._reads_started > ticket:  # began after this call: its answer will do
                return await asyncio.shield(task)
            await asyncio.wait([task])  # an older read: let it finish, then read anew

    async def get_or_build(
        self,
        version: tuple[int, int],
        user_id: int,
        build: Callable[[], Awaitable[QueueAnswers]],
    ) -> bytes:
        if version != self.version:
            self.version, self._answers = version, None
        future = self._answers
        if future is None:
            future = asyncio.get_running_loop().create_future()
            self._answers = future
            try:
                future.set_result(await build())
            except BaseException as exc:
                if self._answers is future:
                    self._answers = None
                future.set_exception(exc)
                future.exception()  # retrieved here; the caller re-raises below
                raise
        answers = await asyncio.shield(future)
        return answers.for_viewer(user_id)


async def _call(read: Callable[[], Awaitable[int]]) -> int:
    return await read()
