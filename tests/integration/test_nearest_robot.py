"""With several robots, a task goes to the robot nearest its pick-up, not the first to ask.

r1 stands parked in room1, r2 in room2 (their workers' rows say so); the older task
starts in room2, the newer in room1.  Eq (3)-(4) alone would give r1, asking first, the
older one (its order term, β = 0.5, outweighs the location term λ = 0.3); r1 leaves it
to r2, idle in its room, and takes the one where it stands.
"""

from __future__ import annotations

from datetime import timedelta

import pytest

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings
from app.core.robot_state import RobotState, RobotStatus
from app.core.roles import Role
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.robot import load_world
from app.scheduler.model import Actor
from app.scheduler.service import QueueService


async def _two_parked_robots_and_two_tasks(
    db: Database, mode: PlannerMode, *, r2_age_s: float = 0.0
) -> tuple[QueueService, ManualClock, int, int]:
    world = load_world()
    clock = ManualClock()
    queue = QueueService(SqlQueueStore(db), clock, PlannerSettings(mode=mode), rooms=world.rooms)
    robots = SqlRobotStore(db)
    for robot, room in (("r1", "room1"), ("r2", "room2")):
        assert await queue.claim(robot, room) is None  # nothing to do yet
    await robots.save(RobotState("r2", RobotStatus.PARKED, 0, believed_room="room2"), clock.now())
    clock.advance(r2_age_s)
    await robots.save(RobotState("r1", RobotStatus.PARKED, 0, believed_room="room1"), clock.now())
    user = await AccountService(db, clock).create_user("pat", "pat-pass-phrase-77", Role.MEMBER)
    actor = Actor(user.id, user.role)
    due = clock.now() + timedelta(hours=1)
    far = await queue.submit(actor, from_room="room2", to_room="room3", deadline=due)
    near = await queue.submit(actor, from_room="room1", to_room="room4", deadline=due)
    return queue, clock, far.id, near.id


@pytest.mark.parametrize("mode", [PlannerMode.PAPER, PlannerMode.OPTIMISE])
@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_two_robots_in_different_rooms_each_get_the_task_where_they_stand(
    db: Database, mode: PlannerMode
) -> None:
    queue, _, far, near = await _two_parked_robots_and_two_tasks(db, mode)
    first = await queue.claim("r1", "room1")
    assert first is not None and first.delivery_id == near
    assert first.module == "find_object"  # already in room1: straight to the parcel
    second = await queue.claim("r2", "room2")
    assert second is not None and second.delivery_id == far
    assert second.module == "find_object"


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_robot_that_went_quiet_is_not_left_work(db: Database) -> None:
    # r2's state is older than the freshness limit: it may be gone, so r1 takes the
    # older task as Eq (3)-(4) orders it.
    queue, _, far, _ = await _two_parked_robots_and_two_tasks(db, PlannerMode.PAPER, r2_age_s=60.0)
    first = await queue.claim("r1", "room1")
    assert first is not None and first.delivery_id == far
