"""What one process holds while it runs: settings, clock, database and services.

Built only by the composition root (``app.main`` for the service, ``app.cli`` for the
command line); everything else receives the pieces it needs.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Protocol

from app.accounts.passwords import PasswordHasher
from app.accounts.ratelimit import SignInThrottle
from app.accounts.service import AccountService
from app.core.clock import Clock, WallClock
from app.core.config import Settings
from app.db import feed
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.events import ROBOT, EventHub, LiveEvent, QueueFeed
from app.office.service import OfficeService
from app.robot.fleet import FLEET_SNAPSHOT_FORMAT, Fleet
from app.robot.sim import Simulator
from app.robot.worker import RobotWorker, WorkerConfig
from app.robot.world import World, load_world
from app.scheduler.batcher import SubmitBatcher
from app.scheduler.model import Actor
from app.scheduler.service import QueueService
from app.scheduler.views import DeliveryView, SubmitRequest


class QueueAnswers(Protocol):
    """One version of the queue, ready to be answered to any viewer."""

    def for_viewer(self, user_id: int) -> bytes:
        """The serialised answer as ``user_id`` sees it."""
        ...


class QueueCache:
    """``GET /api/queue`` answers for one queue version.

    The part every viewer shares (the ranked queue, the owners' names) is built once
    per version, with single flight: while one request builds it, the others wait for
    that build instead of repeating it.  Each viewer's bytes are then derived from it.

    The version itself is read with :meth:`latest`, which lets concurrent requests
    share one read of the database, but only a read that began after they arrived,
    so an answer never predates the request asking for it.
    """

    def __init__(self) -> None:
        self.version: tuple[int, int] = (-1, -1)
        self._answers: asyncio.Future[QueueAnswers] | None = None
        self._read: asyncio.Task[int] | None = None
        self._reads_started = 0  # the number of ``_read``, the latest read

    async def latest(self, read: Callable[[], Awaitable[int]]) -> int:
        """``read()``'s answer from a call that began after this one was made."""
        ticket = self._reads_started
        while True:
            task = self._read
            if task is None or task.done():
                self._reads_started += 1
                task = self._read = asyncio.create_task(_call(read))
                return await asyncio.shield(task)
            if self._reads_started > ticket:  # began after this call: its answer will do
                return await asyncio.shield(task)
            await asyncio.wait([task])  # an older read: let it finish, then read anew

    async def get_or_build(
        self,
        version: tuple[int, int],
        user_id: int,
        build: Callable[[], Awaitable[QueueAnswers]],
    ) -> bytes:
        if version != self.version:
            self.version, self._answers = version, None
        future = self._answers
        if future is None:
            future = asyncio.get_running_loop().create_future()
            self._answers = future
            try:
                future.set_result(await build())
            except BaseException as exc:
                if self._answers is future:
                    self._answers = None
                future.set_exception(exc)
                future.exception()  # retrieved here; the caller re-raises below
                raise
        answers = await asyncio.shield(future)
        return answers.for_viewer(user_id)


async def _call(read: Callable[[], Awaitable[int]]) -> int:
    return await read()


def load_world_setting(value: str) -> World:
    """``ERRAND_WORLD`` is a world name (``office``) or a path to a world file."""
    if value.endswith(".json") or "/" in value:
        return load_world(Path(value))
    return load_world(name=value)


@dataclass
class Container:
    """The process's long-lived objects."""

    settings: Settings
    clock: Clock
    db: Database
    accounts: AccountService
    world: World
    hub: EventHub
    office: OfficeService
    queue: QueueService
    robots: SqlRobotStore
    feed: QueueFeed
    batcher: SubmitBatcher
    sign_in_throttle: SignInThrottle = field(default_factory=SignInThrottle)
    streams: dict[int, int] = field(default_factory=dict)
    """Live-feed connections open in this process, per user id."""
    work_available: asyncio.Event = field(default_factory=asyncio.Event)
    queue_cache: QueueCache = field(default_factory=QueueCache)

    @classmethod
    def build(cls, settings: Settings, clock: Clock | None = None) -> Container:
        clock = clock or WallClock()
        db = Database.connect(settings.database_url)
        world = load_world_setting(settings.world)
        hub = EventHub()
        queue = QueueService(SqlQueueStore(db), clock, settings.planner, rooms=world.rooms)

        async def events_since(after: int) -> object:
            return await queue.events_since(after, limit=1000)

        async def owners(ids: set[int]) -> dict[int, int]:
            return await feed.owners(db, ids)

        return cls(
            settings=settings,
            clock=clock,
            db=db,
            accounts=AccountService(
                db,
                clock,
                settings.token_ttl_s,
                hasher=PasswordHasher(settings.sign_in.hash_concurrency, settings.sign_in.wait_s),
            ),
            sign_in_throttle=SignInThrottle(settings.sign_in),
            world=world,
            hub=hub,
            office=OfficeService(db, clock, world, hub, settings.sim_speed),
            queue=queue,
            robots=SqlRobotStore(db),
            feed=QueueFeed(hub, events_since, owners),
            batcher=SubmitBatcher(queue),
        )

    @property
    def room_names(self) -> tuple[str, ...]:
        return self.world.rooms

    def wake_workers(self) -> None:
        """The queue changed: parked workers in this process look again, the feed reads."""
        self.work_available.set()
        self.feed.poke()

    async def submit_delivery(
        self,
        actor: Actor,
        *,
        command: str,
        from_room: str | None,
        to_room: str,
        deadline: datetime,
        note: str | None,
    ) -> DeliveryView:
        """Submit through the batcher (concurrent submissions share a transaction)."""
        view = await self.batcher.submit(
            actor,
            SubmitRequest(
                from_room=from_room, to_room=to_room, deadline=deadline, command=command, note=note
            ),
        )
        self.wake_workers()
        return view

    async def on_door_changed(self, room: str, open_: bool) -> None:
        """A door changed: the workers apply it and report it as a check event (Eq 5)."""
        self.wake_workers()

    async def close(self) -> None:
        await self.db.dispose()


def build_worker(
    container: Container, robot_id: str | None = None, sim: Simulator | None = None
) -> RobotWorker:
    """A robot worker wired to the container's services (``sim``: one robot of a fleet)."""
    settings = container.settings
    hub = container.hub

    def publish(data: dict[str, object]) -> None:
        hub.publish(LiveEvent(ROBOT, dict(data)))

    return RobotWorker(
        container.world,
        container.queue,
        container.robots,
        container.clock,
        config=WorkerConfig(robot_id=robot_id or settings.robot_id),
        seed=settings.seed,
        speed=container.office.speed,
        door_wishes=container.office.door_wishes,
        publish=publish,
        wake=container.work_available,
        sim=sim,
    )


async def build_workers(container: Container) -> list[RobotWorker]:
    """The workers of ``errand serve``: one, or one per robot of the world's shared office.

    A shared office is restored from the newest fleet snapshot any of its robots saved
    (each saves the whole office), so a restart resumes every robot where it was.
    """
    world = container.world
    if len(world.robots) <= 1:
        return [build_worker(container)]
    states = {s.id: s for s in await container.robots.all()}
    ids = [r.id for r in world.robots]
    newest = max((states[i] for i in ids if i in states), key=lambda s: s.step, default=None)
    snapshot = await container.robots.snapshot(newest.id) if newest is not None else None
    fleet = (
        Fleet.restore(world, snapshot)
        if snapshot is not None and snapshot.get("format") == FLEET_SNAPSHOT_FORMAT
        else Fleet(world, seed=container.settings.seed)
    )
    return [build_worker(container, i, sim=fleet.robot(i)) for i in ids]
