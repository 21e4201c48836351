"""The queue cache shares database reads between requests, never a read older than them."""

from __future__ import annotations

import asyncio

from app.api.queue_cache import QueueCache


async def test_requests_share_only_a_read_that_began_after_they_arrived() -> None:
    cache = QueueCache()
    latest_event = 7
    reads = 0
    reading = asyncio.Event()
    release = asyncio.Event()

    async def read() -> int:
        nonlocal reads
        reads += 1
        reading.set()
        seen = latest_event
        await release.wait()
        return seen

    first = asyncio.create_task(cache.latest(read))
    await reading.wait()
    latest_event = 8  # a change commits while the first read is under way
    later = [asyncio.create_task(cache.latest(read)) for _ in range(5)]
    await asyncio.sleep(0)
    release.set()
    assert await first == 7
    assert [await t for t in later] == [8] * 5
    assert reads == 2  # the five later requests shared one read


async def test_one_build_per_version_serves_every_viewer() -> None:
    cache = QueueCache()
    builds = 0

    class Answers:
        def __init__(self, version: int) -> None:
            self.version = version

        def for_viewer(self, user_id: int) -> bytes:
            return f"v{self.version} for {user_id}".encode()

    async def build(version: int) -> Answers:
        nonlocal builds
        builds += 1
        await asyncio.sleep(0)
        return Answers(version)

    first = await asyncio.gather(
        *(cache.get_or_build((1, 0), user, lambda: build(1)) for user in (1, 2, 3, 1))
    )
    assert first == [b"v1 for 1", b"v1 for 2", b"v1 for 3", b"v1 for 1"] and builds == 1
    assert await cache.get_or_build((2, 0), 2, lambda: build(2)) == b"v2 for 2"
    assert builds == 2
