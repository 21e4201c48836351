"""With several robots, a task where a busy robot's delivery ends is that robot's next.

r2 is on its way to room2 with a parcel (its work ends there); two tasks are ready, one
from room2 and one from room1, in either order.  r1, asking in the corridor, takes the
one from room1 and leaves room2's to r2, which chains it as a robot alone would (optimise
mode).  With only room2's task ready, r1 takes it rather than stand idle.
"""

from __future__ import annotations

from datetime import timedelta

import pytest

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings
from app.core.roles import Role
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.robot import load_world
from app.scheduler.model import Actor
from app.scheduler.service import QueueService


async def _r2_busy_for_room2(db: Database) -> tuple[QueueService, Actor, ManualClock]:
    world = load_world()
    clock = ManualClock()
    queue = QueueService(
        SqlQueueStore(db), clock, PlannerSettings(mode=PlannerMode.OPTIMISE), rooms=world.rooms
    )
    user = await AccountService(db, clock).create_user("pat", "pat-pass-phrase-77", Role.MEMBER)
    actor = Actor(user.id, user.role)
    assert await queue.claim("r1", "corridor") is None  # r1 is known, with nothing to do
    busy = await queue.submit(
        actor, from_room="room3", to_room="room2", deadline=clock.now() + timedelta(hours=1)
    )
    taken = await queue.claim("r2", "room3")
    assert taken is not None and taken.delivery_id == busy.id
    return queue, actor, clock


@pytest.mark.parametrize("room2_first", [True, False])
@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_the_task_where_a_busy_robots_delivery_ends_is_left_to_it(
    db: Database, room2_first: bool
) -> None:
    queue, actor, clock = await _r2_busy_for_room2(db)
    due = clock.now() + timedelta(hours=1)
    ids = {}
    for room in ("room2", "room1") if room2_first else ("room1", "room2"):
        ids[room] = (await queue.submit(actor, from_room=room, to_room="room4", deadline=due)).id
    clock.advance(1.0)
    claimed = await queue.claim("r1", "corridor")
    assert claimed is not None and claimed.delivery_id == ids["room1"]


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_robot_takes_the_only_ready_task_even_where_another_robot_is_going(
    db: Database,
) -> None:
    queue, actor, clock = await _r2_busy_for_room2(db)
    only = await queue.submit(
        actor, from_room="room2", to_room="room4", deadline=clock.now() + timedelta(hours=1)
    )
    clock.advance(1.0)
    claimed = await queue.claim("r1", "corridor")
    assert claimed is not None and claimed.delivery_id == only.id
