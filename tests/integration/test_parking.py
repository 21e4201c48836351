"""Robots out of work park out of the others' way: never in a doorway, not under the lamp."""

from __future__ import annotations

import asyncio
import math
from datetime import timedelta

import pytest

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.robot_state import RobotStatus
from app.core.roles import Role
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.robot import Simulator, World, load_world
from app.robot.driver import deliver, deliver_fleet, run_fleet, run_module
from app.robot.fleet import Fleet
from app.robot.types import Pose
from app.robot.worker import RobotWorker, WorkerConfig
from app.scheduler.model import Actor, DeliveryStatus
from app.scheduler.service import QueueService

DOORWAY_DEPTH = 80.0
"""A robot whose centre is this close (mm) to a door's line, within its span, stands in it
(the robot is 70 mm across: 35 mm of body and a margin a passing robot needs)."""


@pytest.fixture(scope="module")
def office() -> World:
    return load_world()


def in_doorway(world: World, pose: Pose) -> str | None:
    """The room whose doorway the robot stands in, or ``None`` (ground truth, for judging)."""
    for door in world.doors:
        (ax, ay), (bx, by) = door.a, door.b
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        along = ((pose.x - ax) * dx + (pose.y - ay) * dy) / length
        across = abs((pose.x - ax) * dy - (pose.y - ay) * dx) / length
        if -35.0 <= along <= length + 35.0 and across < DOORWAY_DEPTH:
            return door.room
    return None


@pytest.mark.parametrize(
    ("from_room", "to_room"),
    [("room2", "room1"), ("room1", "room3"), ("room3", "room4"), ("room4", "room2")],
)
def test_a_robot_with_no_work_parks_in_its_room_clear_of_the_doorway_and_the_lamp(
    office: World, from_room: str, to_room: str
) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    assert deliver(sim, from_room, to_room, budget=2000, record=False).delivered
    run = run_module(sim, "park", budget=400)
    assert run.succeeded and run.steps < 200
    pose = sim.pose()
    assert sim.ground_truth().region == to_room
    assert in_doorway(office, pose) is None
    lamp = next(light.at for light in office.lights if light.room == to_room)
    assert math.dist((pose.x, pose.y), lamp) > 250.0  # the next parcel's spot stays free


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_worker_out_of_work_parks_its_robot_out_of_the_doorway(db: Database) -> None:
    world = load_world()
    clock = ManualClock()
    queue = QueueService(SqlQueueStore(db), clock, rooms=world.rooms)
    user = await AccountService(db, clock).create_user("pat", "pat-pass-phrase-77", Role.MEMBER)
    actor = Actor(user.id, user.role)
    worker = RobotWorker(
        world,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None, park=True),
        speed=0.0,
        advance_time=clock.advance,
    )
    view = await queue.submit(
        actor, from_room="room2", to_room="room1", deadline=clock.now() + timedelta(minutes=30)
    )
    stats = await asyncio.wait_for(worker.run(asyncio.Event(), until_idle=True), timeout=120)
    assert (await queue.get(actor, view.id)).status is DeliveryStatus.DONE
    assert worker.sim is not None and worker.status is RobotStatus.PARKED
    done_at = stats.tasks[view.id].done_step
    assert done_at is not None and 0 < stats.steps - done_at <= 400  # it drove on to park
    pose = worker.sim.pose()
    assert worker.sim.ground_truth().region == "room1"
    assert in_doorway(world, pose) is None


@pytest.mark.slow
@pytest.mark.parametrize(
    ("seed", "starts", "tasks"),
    [
        # Seed 3: r3 once parked by room3's wall beside its doorway, the door edge-on.
        (
            3,
            {"r1": "corridor_west", "r2": "corridor_east", "r3": "corridor"},
            {"r1": ("room3", "room1"), "r2": ("room2", "room4"), "r3": ("room4", "room3")},
        ),
        (
            1,
            {"r1": "corridor_west", "r2": "corridor_east", "r3": "room3", "r4": "room4"},
            {
                "r1": ("room1", "room3"),
                "r2": ("room2", "room4"),
                "r3": ("room3", "room2"),
                "r4": ("room4", "room1"),
            },
        ),
    ],
)
def test_robots_of_a_fleet_out_of_work_park_out_of_every_doorway(
    office: World, seed: int, starts: dict[str, str], tasks: dict[str, tuple[str, str]]
) -> None:
    fleet = Fleet(office, seed=seed, robots=starts)
    outcomes = deliver_fleet(fleet, tasks, budget=1500, record=False)
    assert all(o.delivered for o in outcomes.values())
    parked = run_fleet(
        fleet, {r: [("park", {})] for r in fleet.robot_ids}, budget=400, record=False
    )
    for robot_id in fleet.robot_ids:
        assert parked.runs[robot_id].succeeded, robot_id
        assert in_doorway(office, fleet.pose(robot_id)) is None, robot_id
