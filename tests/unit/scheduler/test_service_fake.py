"""The queue contract over the in-memory fake store."""

from __future__ import annotations

from tests.unit.scheduler.queue_contract import QueueContract


class TestQueueOnFakeStore(QueueContract):
    """Runs every contract test on :class:`~app.scheduler.fake.InMemoryQueueStore`."""
