"""The robot worker: planner, behaviour modules and simulator joined, on a real database."""

from __future__ import annotations

import asyncio
import itertools
import math
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

import pytest
from sqlalchemy.exc import IntegrityError, OperationalError

from app.accounts.service import AccountService
from app.behaviour.find_object import FindObjectConfig
from app.core.clock import ManualClock
from app.core.roles import Role
from app.db.engine import Database
from app.db.outage import is_outage
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.experiments.runner import DoorEvent, Scenario, TaskSpec, run_scenario, tasks_from_pairs
from app.robot import Simulator, load_world
from app.robot.worker import RobotWorker, WorkerConfig
from app.scheduler.model import Actor, DeliveryStatus, FeedbackKind
from app.scheduler.service import QueueService

WORLD = load_world()


async def test_one_delivery_is_really_delivered() -> None:
    result = await run_scenario(tasks_from_pairs([("room2", "room1")]), seed=1)
    task = result.tasks[0]
    assert task.status == "done" and task.delivered  # the gripped parcel lies in room1
    assert task.steps < 1200, f"room2→room1 took {task.steps} steps"
    modules = [m for _, m, _ in result.stats.modules]
    assert {"go_to_room", "find_object", "release_object"} <= set(modules)


async def test_the_same_seed_gives_the_same_run() -> None:
    a = await run_scenario(tasks_from_pairs([("room4", "room3")]), seed=3)
    b = await run_scenario(tasks_from_pairs([("room4", "room3")]), seed=3)
    assert (a.total_steps, a.energy, a.tasks[0].steps) == (
        b.total_steps,
        b.energy,
        b.tasks[0].steps,
    )


async def test_waits_in_front_of_a_closed_destination_door_then_delivers() -> None:
    door = WORLD.door("room1")
    opens_at = 1500
    samples: list[tuple[int, float, float]] = []

    def observe(sim: Simulator, step: int) -> None:
        pose = sim.pose()
        samples.append((step, pose.x, pose.y))

    scenario = Scenario(
        "corridor",
        (TaskSpec(1, "room2", "room1", 8000),),
        doors=(DoorEvent(0, "room1", False), DoorEvent(opens_at, "room1", True)),
    )
    result = await run_scenario(scenario, seed=1, observe=observe)
    assert result.tasks[0].status == "done" and result.tasks[0].delivered
    assert result.tasks[0].done_step is not None and result.tasks[0].done_step > opens_at

    # The 200 steps before the door opens: the robot stands still within a door's width
    # of the closed door instead of wandering.
    before = [(x, y) for step, x, y in samples if opens_at - 200 <= step < opens_at]
    moved = math.dist(before[0], before[-1])
    distance = math.dist(before[-1], door.centre)
    assert moved < 5.0, f"moved {moved:.1f} mm while the door was closed"
    assert distance < door.width, f"waited {distance:.0f} mm from the door"


@dataclass
class Live:
    """A worker running in the background on a shared queue, observed step by step."""

    queue: QueueService
    worker: RobotWorker
    clock: ManualClock
    poses: dict[int, tuple[float, float]]
    actor: Actor
    paused_steps: list[int]
    """The steps the robot ran as paused (its task held by Wait), in order."""


async def start_worker(db: Database) -> tuple[Live, asyncio.Task[object], asyncio.Event]:
    clock = ManualClock()
    queue = QueueService(SqlQueueStore(db), clock, rooms=WORLD.rooms)
    user = await AccountService(db, clock).create_user("alice", "alice-pass-phrase-7", Role.MEMBER)
    poses: dict[int, tuple[float, float]] = {}
    paused_steps: list[int] = []

    def on_step(sim: Simulator, step: int) -> None:
        pose = sim.pose()
        poses[step] = (pose.x, pose.y)
        if worker.assignment is not None and worker.assignment.paused:
            paused_steps.append(step)

    worker = RobotWorker(
        WORLD,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None),
        speed=0.0,
        advance_time=clock.advance,
        on_step=on_step,
    )
    stop = asyncio.Event()
    task = asyncio.create_task(worker.run(stop))
    return Live(queue, worker, clock, poses, Actor(user.id, user.role), paused_steps), task, stop


async def wait_for(condition: Callable[[], bool], *, within_s: float = 300.0) -> None:
    """Yield to the worker until ``condition()`` holds.

    Bounded by wall time, not by a count of yields: the worker's database calls run in
    threads, so how many yields they take depends on how loaded the machine is.
    """
    loop = asyncio.get_running_loop()
    deadline = loop.time() + within_s
    while loop.time() < deadline:
        if condition():
            return
        await asyncio.sleep(0)
    raise AssertionError("condition not reached")


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_wait_before_the_pick_up_frees_the_robot_for_other_work(db: Database) -> None:
    live, task, stop = await start_worker(db)
    try:
        deadline = live.clock.now() + timedelta(minutes=30)
        view = await live.queue.submit(
            live.actor, from_room="room2", to_room="room1", deadline=deadline
        )
        other = await live.queue.submit(
            live.actor, from_room="room3", to_room="room4", deadline=deadline
        )
        live.worker.wake.set()
        await wait_for(lambda: live.worker.sim is not None and live.worker.sim.step_count >= 150)
        assert live.worker.assignment is not None
        assert live.worker.assignment.delivery_id == view.id
        assert not live.worker.assignment.carrying
        await live.queue.feedback(live.actor, view.id, FeedbackKind.WAIT)
        live.worker.wake.set()
        asked_at = live.worker.sim.step_count if live.worker.sim else 0
        await wait_for(
            lambda: (
                live.worker.assignment is not None
                and live.worker.assignment.delivery_id == other.id
            )
        )
        assert live.worker.sim is not None
        assert live.worker.sim.step_count - asked_at <= 20
        held = await live.queue.get(live.actor, view.id)
        assert held.status is DeliveryStatus.WAITING and held.delivery.robot_id is None
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=30)


async def test_wait_with_the_parcel_aboard_stops_the_robot_and_critical_resumes(
    db: Database,
) -> None:
    live, task, stop = await start_worker(db)
    try:
        view = await live.queue.submit(
            live.actor,
            from_room="room2",
            to_room="room1",
            deadline=live.clock.now() + timedelta(minutes=30),
        )
        live.worker.wake.set()
        await wait_for(
            lambda: live.worker.assignment is not None and live.worker.assignment.carrying
        )
        await live.queue.feedback(live.actor, view.id, FeedbackKind.WAIT)
        live.worker.wake.set()
        asked_at = live.worker.sim.step_count if live.worker.sim else 0
        await wait_for(lambda: live.worker.status == "paused")
        assert live.worker.sim is not None
        # The first step the robot ran held by Wait (the test itself looks only when the
        # worker yields, every few steps).
        paused_at = live.paused_steps[0]
        assert paused_at - asked_at <= 3, f"stopped {paused_at - asked_at} steps after Wait"
        await wait_for(
            lambda: live.worker.sim is not None and live.worker.sim.step_count >= paused_at + 100
        )
        still = math.dist(live.poses[paused_at + 2], live.poses[paused_at + 100])
        assert still < 1.0, f"drifted {still:.2f} mm while paused"

        await live.queue.feedback(live.actor, view.id, FeedbackKind.CRITICAL)
        live.worker.wake.set()
        await wait_for(lambda: live.worker.status == "working")
        done = await _wait_status(live, view.id, DeliveryStatus.DONE)
        assert done
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=30)


async def _wait_status(live: Live, delivery_id: int, status: DeliveryStatus) -> bool:
    """Poll the delivery (bounded: at most 4,000 looks, the worker runs in between)."""
    for _ in range(4000):
        view = await live.queue.get(live.actor, delivery_id)
        if view.status is status:
            return True
        await asyncio.sleep(0.002)
    return False


async def test_a_retry_after_stuck_starts_the_module_afresh_and_puts_the_parcel_down_again() -> (
    None
):
    # As the robot closes in on the parcel waiting in room2, someone else takes it (in a
    # shared office: another robot).  find_object finds nothing and reports STUCK.  Each
    # retry must be a real one: a fresh module with its whole stuck limit (not the old
    # one, STUCK again at the next step), and the sender puts the parcel down again, where
    # the robot, standing at the lamp by then, has to come round to find it.
    taken: list[tuple[int, str]] = []
    placed_after: set[str] = set()

    def thief(sim: Simulator, step: int) -> None:
        truth = sim.ground_truth()
        if taken:
            placed_after.update(o.name for o in truth.objects if o.region == "room2")
            return
        if truth.region != "room2" or truth.holding is not None:
            return
        for obj in truth.objects:
            near = math.dist((obj.x, obj.y), (truth.pose.x, truth.pose.y)) < 250.0
            if obj.region == "room2" and not obj.held and near:
                sim.collect(obj.name)
                taken.append((step, obj.name))

    result = await run_scenario(tasks_from_pairs([("room2", "room1")]), seed=1, observe=thief)
    assert taken, "the robot never reached room2"
    assert placed_after - {taken[0][1]}, "no parcel was put down again in room2"
    task = result.tasks[0]
    assert task.status == "done" and task.delivered, task.failure_reason
    # The first attempt found nothing: STUCK after find_object's whole stuck limit.
    assert task.steps - taken[0][0] >= FindObjectConfig().stuck_after, task


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_the_api_gets_a_turn_every_few_steps_while_the_robot_runs_at_speed_0(
    db: Database,
) -> None:
    # What the API needs at speed 0: the event loop comes round between a few steps,
    # never after a whole delivery.  Another task records the step count at each of its
    # turns; between two turns the robot may have moved at most `yield_every` steps.
    live, task, stop = await start_worker(db)
    turns: list[int] = []
    try:
        view = await live.queue.submit(
            live.actor,
            from_room="room4",
            to_room="room3",
            deadline=live.clock.now() + timedelta(minutes=30),
        )
        live.worker.wake.set()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 300.0  # bounded: the delivery takes a few hundred steps
        while loop.time() < deadline:
            sim = live.worker.sim
            turns.append(sim.step_count if sim is not None else 0)
            if live.worker.stats.finished == [view.id]:
                break
            await asyncio.sleep(0)
        assert live.worker.stats.finished == [view.id]
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=30)
    gaps = [b - a for a, b in itertools.pairwise(turns)]
    assert turns[-1] >= 300, f"the delivery took only {turns[-1]} steps"
    assert max(gaps) <= WorkerConfig().yield_every, f"{max(gaps)} steps without a turn"


class _FlakyQueue(QueueService):
    """The real queue service, whose first ``claim`` calls raise ``error`` instead."""

    def __init__(self, *args: Any, error: Exception, times: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.error = error
        self.times = times
        self.raised = 0

    async def claim(self, *args: Any, **kwargs: Any) -> Any:
        if self.raised < self.times:
            self.raised += 1
            raise self.error
        return await super().claim(*args, **kwargs)


async def _run_with_flaky_claims(db: Database, error: Exception, times: int) -> _FlakyQueue:
    clock = ManualClock()
    queue = _FlakyQueue(SqlQueueStore(db), clock, rooms=WORLD.rooms, error=error, times=times)
    name = f"user{id(queue)}"
    user = await AccountService(db, clock).create_user(name, "a-pass-phrase-7", Role.MEMBER)
    await queue.submit(
        Actor(user.id, user.role),
        from_room="room4",
        to_room="room3",
        deadline=clock.now() + timedelta(minutes=30),
    )
    worker = RobotWorker(
        WORLD,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None, retry_s=0.01),
        speed=0.0,
        advance_time=clock.advance,
        outage=is_outage,
    )
    stats = await asyncio.wait_for(worker.run(asyncio.Event(), until_idle=True), timeout=120)
    assert len(stats.finished) == 1
    return queue


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_database_outage_is_waited_out_and_the_delivery_still_done(db: Database) -> None:
    # Twice the database is not there when the robot asks for work (a lock held too
    # long, a connection refused): the worker waits, asks again and delivers.
    locked = OperationalError("SELECT", {}, sqlite3.OperationalError("database is locked"))
    queue = await _run_with_flaky_claims(db, locked, times=1)
    assert queue.raised == 1
    refused = OperationalError("connect", {}, ConnectionRefusedError(111, "refused"))
    queue = await _run_with_flaky_claims(db, refused, times=1)
    assert queue.raised == 1


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
@pytest.mark.parametrize(
    "bug",
    [
        IntegrityError("INSERT", {}, sqlite3.IntegrityError("UNIQUE constraint failed")),
        ValueError("a value the code should never have made"),
        LookupError("no such thing"),
    ],
    ids=["integrity", "value", "lookup"],
)
async def test_a_bug_is_not_mistaken_for_an_outage_it_stops_the_worker(
    db: Database, bug: Exception
) -> None:
    with pytest.raises(type(bug)):
        await _run_with_flaky_claims(db, bug, times=1)
