"""Group commit for submissions: concurrent ``submit`` calls share one transaction.

While one batch is being written, new submissions gather; the next batch takes all
of them at once.  A lone request is written at once (no added latency); under load,
one transaction carries many rows, which is what keeps SQLite's single writer fast.
Each caller gets its own result or its own domain error, exactly as if it had called
``QueueService.submit`` alone.
"""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field

from app.scheduler.errors import DomainError
from app.scheduler.model import Actor
from app.scheduler.service import QueueService
from app.scheduler.views import DeliveryView, SubmitRequest

MAX_BATCH = 256


@dataclass
class _Pending:
    actor: Actor
    request: SubmitRequest
    future: asyncio.Future[DeliveryView] = field(
        default_factory=lambda: asyncio.get_running_loop().create_future()
    )


class SubmitBatcher:
    """Funnels submissions into :meth:`QueueService.submit_many`, one batch at a time."""

    def __init__(self, queue: QueueService, max_batch: int = MAX_BATCH) -> None:
        self._queue = queue
        self._max_batch = max_batch
        self._pending: list[_Pending] = []
        self._writer: asyncio.Task[None] | None = None

    async def submit(self, actor: Actor, request: SubmitRequest) -> DeliveryView:
        """Queue one delivery; raises the same domain errors as ``QueueService.submit``."""
        item = _Pending(actor, request)
        self._pending.append(item)
        if self._writer is None or self._writer.done():
            self._writer = asyncio.create_task(self._drain(), name="submit-batcher")
        return await item.future

    async def _drain(self) -> None:
        while self._pending:
            batch, self._pending = (
                self._pending[: self._max_batch],
                self._pending[self._max_batch :],
            )
            try:
                results = await self._queue.submit_many([(p.actor, p.request) for p in batch])
            except BaseException as exc:  # the whole transaction failed: tell every caller
                for p in batch:
                    if not p.future.done():
                        p.future.set_exception(exc)
                if not isinstance(exc, Exception):
                    raise
                continue
            for p, result in zip(batch, results, strict=True):
                if p.future.done():  # the caller went away (cancelled request)
                    continue
                if isinstance(result, DomainError):
                    p.future.set_exception(result)
                else:
                    p.future.set_result(result)
