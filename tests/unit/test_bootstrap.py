"""The bootstrap: one object graph per process, and the rule that a user's write wakes
the robots, kept in one place (the users' queue store)."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

import pytest

from app import bootstrap
from app.core.clock import ManualClock
from app.core.config import Settings
from app.core.default_library import DEFAULT_LIBRARY
from app.core.roles import Role
from app.robot.world import load_world
from app.scheduler.errors import NotFound
from app.scheduler.fake import InMemoryQueueStore
from app.scheduler.model import Actor

MEMBER = Actor(1, Role.MEMBER)


async def test_a_committed_writing_unit_wakes_and_nothing_else_does(clock: ManualClock) -> None:
    woken: list[int] = []
    store = bootstrap.WakingStore(
        InMemoryQueueStore(DEFAULT_LIBRARY, seeded_at=clock.now()), lambda: woken.append(1)
    )
    async with store.snapshot() as unit:
        await unit.library()
    assert woken == []
    with pytest.raises(RuntimeError):
        async with store.transaction() as unit:
            await unit.record_travel("corridor", "room1", 100.0)
            raise RuntimeError("the unit fails half-way")
    assert woken == []
    async with store.snapshot() as unit:
        assert await unit.travel_costs() == {}  # rolled back
    async with store.transaction() as unit:
        await unit.record_travel("corridor", "room1", 100.0)
    assert woken == [1]


async def test_build_wires_the_users_queue_to_wake_and_the_robots_queue_not(
    clock: ManualClock, tmp_path: Path
) -> None:
    world = load_world()
    settings = Settings(database_url=f"sqlite+aiosqlite:///{tmp_path / 'unused.db'}")
    store = InMemoryQueueStore(DEFAULT_LIBRARY, seeded_at=clock.now())
    container = bootstrap.build(settings, clock=clock, world=world, store=store)
    try:
        assert container.world is world and container.clock is clock
        assert container.queue.rooms == container.robot_queue.rooms == frozenset(world.rooms)
        container.work_available.clear()
        with pytest.raises(NotFound):
            await container.queue.cancel(MEMBER, 999)
        assert not container.work_available.is_set()  # refused: the unit rolled back
        await container.queue.submit(
            MEMBER,
            from_room="room2",
            to_room="room1",
            deadline=clock.now() + timedelta(minutes=10),
        )
        assert container.work_available.is_set()
        container.work_available.clear()
        assignment = await container.robot_queue.claim("r1", "corridor")
        assert assignment is not None  # the robot sees the users' delivery: one queue
        assert not container.work_available.is_set()

        worker = bootstrap.build_worker(container, "r7", speed=0.0, door_wishes=None)
        assert (worker.robot_id, worker.queue, worker.wake) == (
            "r7",
            container.robot_queue,
            container.work_available,
        )
    finally:
        await container.close()
