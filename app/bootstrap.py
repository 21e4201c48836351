"""The one place that builds a process's object graph.

Every process of Errand is put together here, from its settings, with overrides where
the process differs from the service:

* ``errand serve`` — :func:`build`, then :func:`build_workers` (``create_app``'s lifespan);
* ``errand worker`` — :func:`build`, then :func:`running_worker` for its robot (with
  ``ERRAND_WORLD_URL`` its robot is a :class:`~app.world.remote.RemoteBody` of that
  world process; without it, the worker's own embedded office);
* ``errand world`` — :func:`build`, then :func:`build_world` (the office of every robot);
* ``errand serve`` with ``ERRAND_WORLD_URL`` runs no robot: :func:`build_observer`
  shows the world's robots on its dashboard instead;
* ``errand simulate`` and the experiments (:mod:`app.experiments.runner`) — :func:`build`
  with a simulated clock, their world and a temporary database, then :func:`build_worker`
  with their pacing hooks (or one robot of a shared office as ``sim``);
* ``errand users`` — :func:`build`, for its account service.

Overrides, never hand wiring: ``clock`` (a ``ManualClock`` in simulations), ``world``
(a :class:`~app.robot.world.World` instead of the one ``settings.world`` names),
``store`` (a :class:`~app.scheduler.ports.QueueStore` instead of SQL on
``settings.database_url``, e.g. the in-memory fake), and for a worker ``sim`` (its
simulator), ``config``, ``speed``, ``door_wishes``, ``telemetry``, ``advance_time`` and
``on_step``.

One rule lives here and nowhere else: **a user's write wakes the robots**.  The users'
queue service writes through a :class:`WakingStore`, so every committed submission,
feedback, cancel, sequence or library version wakes this process's parked workers and
its live feed; the office service does the same after a door or speed change.  The
workers' own queue service writes through the plain store, so a robot's claims, reports
and heartbeats do not wake it.  Other processes learn of changes through PostgreSQL
NOTIFY (``app.main`` and ``errand worker`` listen, and wake on every committed event,
their own included) or at their next poll.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable, Mapping
from contextlib import AbstractAsyncContextManager, asynccontextmanager
from enum import Enum
from functools import partial
from pathlib import Path
from typing import Literal

from app.accounts.passwords import PasswordHasher
from app.accounts.ratelimit import SignInThrottle
from app.accounts.service import AccountService
from app.container import Container
from app.core.clock import Clock, WallClock
from app.core.config import Settings
from app.core.telemetry import RobotTelemetry
from app.db import feed
from app.db.engine import Database
from app.db.outage import is_outage
from app.db.outbox import SqlWebhookOutbox
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.db.world_repository import SqlWorldStore
from app.events import ROBOT, EventHub, LiveEvent, QueueFeed
from app.metrics import Metrics, time_planner
from app.office.service import OfficeService
from app.robot.body import RobotBody
from app.robot.fleet import FLEET_SNAPSHOT_FORMAT, Fleet
from app.robot.legs import leg_lengths
from app.robot.sim import Pose
from app.robot.worker import RobotWorker, WorkerConfig
from app.robot.world import World, load_world
from app.scheduler.batcher import SubmitBatcher
from app.scheduler.estimates import MapPrior
from app.scheduler.model import EventRecord
from app.scheduler.notices import DeliveryBrief
from app.scheduler.ports import QueueStore, QueueUnit
from app.scheduler.service import QueueService
from app.scheduler.stalls import record_stall
from app.webhooks import WebhookSender
from app.world.remote import RemoteBody, WorldObserver, robot_telemetry
from app.world.server import DEFAULT_WORLD_URL, WorldConfig, WorldServer


class _Default(Enum):
    PROCESS = "process"


DoorWishes = Callable[[], Awaitable[Mapping[str, bool]]]
"""Where a worker reads the doors' wanted state: room → open."""

PROCESS = _Default.PROCESS
"""For a worker's ``speed`` or ``door_wishes``: what the process's operators set (the
office service reads it from the database)."""


def load_world_setting(value: str) -> World:
    """``ERRAND_WORLD`` is a world name (``office``) or a path to a world file."""
    if value.endswith(".json") or "/" in value:
        return load_world(Path(value))
    return load_world(name=value)


class WakingStore:
    """A :class:`~app.scheduler.ports.QueueStore` that calls ``wake()`` after each
    writing unit commits.

    A unit that raises (and so rolls back) wakes nobody; read-only units pass straight
    through.  A unit that commits wakes whether or not it changed a row (a batch of
    submissions that were all refused, say): a wake-up is a hint, and a needless one
    costs a parked robot one look at the queue.  ``wake`` must not block: it sets events.
    """

    def __init__(self, inner: QueueStore, wake: Callable[[], None]) -> None:
        self._inner = inner
        self._wake = wake

    @asynccontextmanager
    async def transaction(self) -> AsyncIterator[QueueUnit]:
        async with self._inner.transaction() as unit:
            yield unit
        self._wake()  # reached only when the inner unit committed

    def snapshot(self) -> AbstractAsyncContextManager[QueueUnit]:
        return self._inner.snapshot()


def build(
    settings: Settings,
    *,
    clock: Clock | None = None,
    world: World | None = None,
    store: QueueStore | None = None,
) -> Container:
    """Every long-lived object of one process, wired; nothing connects yet.

    ``clock`` defaults to the wall clock, ``world`` to the one ``settings.world`` names,
    ``store`` to the SQL queue on ``settings.database_url``.
    """
    clock = clock or WallClock()
    db = Database.connect(settings.database_url)
    world = world or load_world_setting(settings.world)
    hub = EventHub()
    work_available = asyncio.Event()
    queue_store = store or SqlQueueStore(db)

    # The feed tails the users' queue, whose store wakes the feed: the two closures
    # below are called only once both exist.
    async def events_since(after: int) -> list[EventRecord]:
        return await users_queue.events_since(after, limit=1000)

    async def briefs(ids: set[int]) -> dict[int, DeliveryBrief]:
        return await feed.briefs(db, ids)

    webhooks = (
        WebhookSender(
            SqlWebhookOutbox(db),
            settings.webhook_url,
            settings.webhook_secret.get_secret_value(),
            clock,
        )
        if settings.webhook_url is not None and settings.webhook_secret is not None
        else None
    )
    queue_feed = QueueFeed(
        hub, events_since, briefs, on_notice=webhooks.enqueue if webhooks else None
    )

    def wake() -> None:
        work_available.set()
        queue_feed.poke()

    prior = MapPrior.from_lengths(leg_lengths(world))

    def queue_service(store: QueueStore) -> QueueService:
        return QueueService(store, clock, settings.planner, rooms=world.rooms, prior=prior)

    users_queue = queue_service(WakingStore(queue_store, wake))
    robot_queue = queue_service(queue_store)
    metrics = Metrics()
    time_planner(metrics, robot_queue)
    return Container(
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
        office=OfficeService(db, clock, world, hub, settings.sim_speed, on_change=wake),
        queue=users_queue,
        robot_queue=robot_queue,
        metrics=metrics,
        robots=SqlRobotStore(db),
        feed=queue_feed,
        batcher=SubmitBatcher(users_queue),
        work_available=work_available,
        wake_workers=wake,
        webhooks=webhooks,
    )


def build_worker(
    container: Container,
    robot_id: str | None = None,
    *,
    sim: RobotBody | None = None,
    config: WorkerConfig | None = None,
    start: str | Pose = "corridor",
    speed: float | Literal[_Default.PROCESS] = PROCESS,
    door_wishes: DoorWishes | Literal[_Default.PROCESS] | None = PROCESS,
    telemetry: bool = True,
    advance_time: Callable[[float], object] | None = None,
    on_step: Callable[[RobotBody, int], None] | None = None,
) -> RobotWorker:
    """A robot worker on the container's world, queue, robot store and clock.

    ``robot_id`` defaults to ``settings.robot_id`` (``config``, when given, names the
    robot instead); ``sim`` is its simulator when the caller owns it (one robot of a
    shared office), else the worker restores or starts its own.  ``speed`` and
    ``door_wishes`` default to what operators set (:data:`PROCESS`); a number, or a
    callable giving the doors (``None``: doors never change), overrides them.
    ``telemetry`` publishes the robot's state on the live feed.  ``advance_time`` and
    ``on_step`` go to :class:`~app.robot.worker.RobotWorker` as they are.
    """
    settings = container.settings
    hub = container.hub
    remote = sim is None and settings.world_url is not None
    robot_id = config.robot_id if config is not None else robot_id or settings.robot_id
    if remote:
        assert settings.world_url is not None and settings.world_token is not None
        sim = RemoteBody(
            settings.world_url,
            robot_id,
            container.world,
            token=settings.world_token.get_secret_value(),
        )
        speed = 0.0  # the world paces its ticks; the worker answers as fast as it can
    body = sim

    worker_config = config or WorkerConfig(
        robot_id=robot_id,
        stall_notice_s=settings.stall_notice_s,
        door_wait_s=settings.door_wait_s,
    )

    def publish(telemetry: RobotTelemetry) -> None:
        data = telemetry.to_json()
        hub.publish(LiveEvent(ROBOT, data))
        container.metrics.observe_telemetry(telemetry, worker_config.step_s)
        if isinstance(body, RemoteBody):
            body.send_telemetry(data)  # the world hands it to every API process

    return RobotWorker(
        container.world,
        container.robot_queue,
        container.robots,
        container.clock,
        config=worker_config,
        seed=settings.seed,
        start=start,
        speed=container.office.speed if speed is PROCESS else speed,
        door_wishes=container.office.door_wishes if door_wishes is PROCESS else door_wishes,
        publish=publish if telemetry else None,
        advance_time=advance_time,
        on_step=on_step,
        wake=container.work_available,
        sim=sim,
        outage=is_outage,
        on_stall=partial(record_stall, container.robot_queue.store),
    )


@asynccontextmanager
async def running_worker(
    container: Container, robot_id: str | None = None
) -> AsyncIterator[RobotWorker]:
    """``errand worker``'s worker (:func:`build_worker`), its robot ready to drive.

    A remote robot is connected first (waiting, retrying, until its world is up) and
    disconnected at the end.
    """
    worker = build_worker(container, robot_id)
    body = worker.sim
    if isinstance(body, RemoteBody):
        await body.start()
    try:
        yield worker
    finally:
        if isinstance(body, RemoteBody):
            await body.close()


async def build_world(container: Container, *, url: str | None = None) -> WorldServer:
    """``errand world``: the office of every robot of the world file, resumed from its
    newest checkpoint, listening at ``url`` (default ``ERRAND_WORLD_URL``, else
    ``ws://127.0.0.1:8765``) and paced by the operators' speed factor."""
    settings = container.settings
    world = container.world
    store = SqlWorldStore(container.db, container.clock)
    state = await store.load(world.name)
    fleet = (
        Fleet.restore(world, state["fleet"])
        if state is not None
        else Fleet(world, seed=settings.seed)
    )
    if settings.world_token is None:
        raise ValueError("`errand world` needs ERRAND_WORLD_TOKEN")
    return WorldServer(
        fleet,
        token=settings.world_token.get_secret_value(),
        url=url or settings.world_url or DEFAULT_WORLD_URL,
        checkpoints=store,
        speed=container.office.speed,
        config=WorldConfig(
            tick_deadline_s=settings.world_tick_deadline_s,
            checkpoint_every=settings.world_checkpoint_every,
        ),
        min_distance=None if state is None else state.get("min_distance"),
        outage=is_outage,
    )


def build_observer(container: Container) -> WorldObserver | None:
    """With ``ERRAND_WORLD_URL``: what shows the world's robots on this process's
    dashboard (each observation becomes live ``robot`` events); else None."""
    url = container.settings.world_url
    token = container.settings.world_token
    if url is None or token is None:  # the settings allow no URL without a token
        return None
    last: dict[str, tuple[int, str | None, object]] = {}

    def publish(observation: dict[str, object]) -> None:
        for telemetry in robot_telemetry(observation, container.clock.now()):
            key = (telemetry.step, telemetry.module, telemetry.status)
            if last.get(telemetry.robot_id) == key:
                continue  # nothing moved
            last[telemetry.robot_id] = key
            container.hub.publish(LiveEvent(ROBOT, telemetry.to_json()))

    return WorldObserver(url, publish, token=token.get_secret_value())


async def build_workers(container: Container) -> list[RobotWorker]:
    """The workers of ``errand serve``: one, or one per robot of the world's shared office;
    none with ``ERRAND_WORLD_URL`` (the world's own workers drive its robots).

    A shared office is restored from the newest fleet snapshot any of its robots saved
    (each saves the whole office), so a restart resumes every robot where it was.
    """
    world = container.world
    if container.settings.world_url is not None:
        return []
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
