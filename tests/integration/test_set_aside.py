"""A closed door with an empty-handed robot: the delivery is set aside, other work is
done, and it is delivered once the door opens (real SQLite, the worker at speed 0)."""

from __future__ import annotations

import asyncio
import time
from datetime import UTC, datetime, timedelta
from functools import partial

import pytest

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.roles import Role
from app.db.engine import Database
from app.db.figures import set_aside_rooms
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.events import EventHub
from app.office.service import OfficeService
from app.robot import load_world
from app.robot.worker import RobotWorker, WorkerConfig
from app.scheduler.model import Actor, DeliveryStatus
from app.scheduler.service import QueueService
from app.scheduler.stalls import record_stall
from app.scheduler.wording import status_text
from tests.conftest import BACKENDS

WORLD = load_world()
T0 = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
CLOSED_FOR = timedelta(minutes=3)


@pytest.mark.parametrize("backend", BACKENDS, indirect=True)
async def test_a_door_closed_for_three_minutes_sets_the_delivery_aside_until_it_opens(
    db: Database,
) -> None:
    clock = ManualClock(T0)
    store = SqlQueueStore(db)
    queue = QueueService(store, clock, rooms=WORLD.rooms)
    office = OfficeService(db, clock, WORLD, EventHub(), 0.0)
    owner = await AccountService(db, clock).create_user("ines", "ines-pass-phrase-7", Role.MEMBER)
    actor = Actor(owner.id, owner.role)
    await office.set_door("room1", False, None)
    worker = RobotWorker(
        WORLD,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None, stall_notice_s=30.0, door_wait_s=120.0),
        speed=0.0,
        door_wishes=office.door_wishes,
        advance_time=clock.advance,
        on_stall=partial(record_stall, store),
    )
    blocked = await queue.submit(
        actor, from_room="room1", to_room="room2", deadline=T0 + timedelta(minutes=20)
    )
    other = await queue.submit(
        actor, from_room="room3", to_room="room4", deadline=T0 + timedelta(minutes=40)
    )
    stop = asyncio.Event()
    task = asyncio.create_task(worker.run(stop))
    seen_aside: list[str] = []
    opened_at: datetime | None = None
    deadline = time.monotonic() + 240  # a generous wall bound; the loop ends on a state
    try:
        for _ in range(200_000):
            assert time.monotonic() < deadline, "the deliveries did not finish in time"
            now = clock.now()
            if opened_at is None and now - T0 >= CLOSED_FOR:
                await office.set_door("room1", True, None)
                opened_at = now
            b = await queue.get(actor, blocked.id)
            if b.status is DeliveryStatus.DONE:
                break
            if opened_at is None and b.status is DeliveryStatus.QUEUED and not seen_aside:
                aside = await set_aside_rooms(db, [b.id])
                if aside:
                    seen_aside.append(status_text(b, set_aside_at=aside.get(b.id)))
            if worker.assignment is None and opened_at is None:
                clock.advance(0.5)  # nothing to do until the door opens: time passes
            await asyncio.sleep(0.002)
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=30)
    done = await queue.get(actor, blocked.id, events_limit=1000)
    assert done.status is DeliveryStatus.DONE
    kinds = [e.kind for e in done.events]
    (aside_event,) = [e for e in done.events if e.kind == "set_aside"]
    assert aside_event.data["room"] == "room1"
    assert 120.0 <= aside_event.data["waited_s"] < 121.0
    assert opened_at is not None and aside_event.at < opened_at
    assert seen_aside == ["set aside: room1's door is closed"]
    # claimed, set aside, claimed again only after the door opened
    claims = [e for e in done.events if e.kind == "claimed"]
    assert len(claims) == 2, kinds
    assert claims[0].at < aside_event.at and claims[1].at >= opened_at
    finished = await queue.get(actor, other.id)
    assert finished.status is DeliveryStatus.DONE
    # the robot did the other delivery between setting this one aside and finishing it
    assert finished.delivery.finished_at is not None and done.delivery.finished_at is not None
    assert aside_event.at < finished.delivery.finished_at < done.delivery.finished_at
    # the owner's history says why it went back to the queue
    assert "set_aside" in kinds and kinds.index("set_aside") < kinds.index("done")
