"""Fixtures for the scheduler's unit tests: the in-memory store, a service, actors."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable

import pytest

from app.core.clock import ManualClock
from app.scheduler.fake import InMemoryQueueStore
from app.scheduler.ports import QueueStore
from tests.unit.scheduler.support import default_library


@pytest.fixture
async def store_factory(clock: ManualClock) -> AsyncIterator[Callable[[], QueueStore]]:
    """Opens the same in-memory store again (a "restart" keeps the data)."""
    store = InMemoryQueueStore(default_library(), seeded_at=clock.now())
    yield lambda: store
