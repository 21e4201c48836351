"""A robot waiting for a doorway another robot holds is not at a closed door.

r2 holds room3's doorway (door reservations) for its first ``HOLD_TICKS`` ticks; r1's
worker goes to room3 for a delivery and waits for it.  The wait is a doorway wait: its
own status, no stall notice, and the delivery is never set aside for it, although the
closed-door limits (``stall_notice_s``, ``door_wait_s``) are far shorter than the wait.
"""

from __future__ import annotations

import asyncio
from datetime import timedelta

import pytest

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.percept import MotorCommand
from app.core.robot_state import RobotStatus
from app.core.roles import Role
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.robot import load_world
from app.robot.body import RobotBody
from app.robot.fleet import Fleet
from app.robot.worker import RobotWorker, WorkerConfig
from app.scheduler.model import Actor, DeliveryStatus
from app.scheduler.service import QueueService

HOLD_TICKS = 500
"""Ticks r2 asks for room3's doorway (it holds it from the first tick)."""


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_robot_waiting_for_a_reserved_doorway_is_not_held_at_a_closed_door(
    db: Database,
) -> None:
    world = load_world()
    clock = ManualClock()
    queue = QueueService(SqlQueueStore(db), clock, rooms=world.rooms)
    user = await AccountService(db, clock).create_user("pat", "pat-pass-phrase-77", Role.MEMBER)
    actor = Actor(user.id, user.role)
    fleet = Fleet(world, seed=1, robots={"r1": "corridor", "r2": "room2"})
    assert fleet.robot("r1").percept().door_granted is True  # reservations are on
    stalls: list[str] = []
    statuses: list[RobotStatus] = []

    async def on_stall(robot_id: str, *_: object) -> None:
        stalls.append(robot_id)

    worker = RobotWorker(
        world,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None, stall_notice_s=1.0, door_wait_s=3.0),
        speed=0.0,
        advance_time=clock.advance,
        sim=fleet.robot("r1"),
        on_stall=on_stall,
        on_step=lambda _body, _step: statuses.append(worker.status),
    )

    async def hold_room3(body: RobotBody) -> None:
        for _ in range(HOLD_TICKS):
            await body.step_async(MotorCommand(0.0, 0.0, door_request="room3"))
        body.release()

    view = await queue.submit(
        actor, from_room="room3", to_room="room4", deadline=clock.now() + timedelta(hours=1)
    )
    stats, _ = await asyncio.wait_for(
        asyncio.gather(worker.run(asyncio.Event(), until_idle=True), hold_room3(fleet.robot("r2"))),
        timeout=300,
    )
    done = await queue.get(actor, view.id)
    assert done.status is DeliveryStatus.DONE
    waited = statuses.count(RobotStatus.DOORWAY_WAIT)
    # 3 s of closed-door wait is 47 steps: the doorway wait lasted far longer.
    assert waited > 100
    assert RobotStatus.WAITING_AT_DOOR not in statuses
    assert stalls == []
    assert "set_aside" not in [e.kind for e in done.events]
    assert stats.stuck_reports == 0
