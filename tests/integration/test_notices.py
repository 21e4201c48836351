"""Notices from a real run: picked up, held up at a closed door, delivered — to the owner
and the operators on the live feed."""

from __future__ import annotations

import asyncio
from datetime import UTC, datetime, timedelta
from functools import partial

import pytest

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings
from app.core.roles import Role
from app.db import feed as feed_reads
from app.db.engine import Database
from app.db.outbox import SqlWebhookOutbox
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.events import NOTICE, EventHub, LiveEvent, QueueFeed
from app.robot import Simulator, load_world
from app.robot.worker import RobotWorker, WorkerConfig
from app.scheduler.model import Actor, DeliveryStatus, EventRecord, Order
from app.scheduler.notices import DeliveryBrief, Notice, NoticeKind, notice_for
from app.scheduler.service import QueueService
from app.scheduler.stalls import record_stall
from app.webhooks import WebhookSender

WORLD = load_world()
T0 = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
OPENS_AT = 1500  # steps: 96 s of simulated time, the door closed from the start


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_closed_door_gives_one_stall_notice_and_the_owner_hears_each_step(
    db: Database,
) -> None:
    clock = ManualClock(T0)
    store = SqlQueueStore(db)
    queue = QueueService(store, clock, rooms=WORLD.rooms)
    accounts = AccountService(db, clock)
    owner = await accounts.create_user("nadia", "nadia-pass-phrase-7", Role.MEMBER)
    doors = {"room1": False}
    opened_at: list[datetime] = []

    def on_step(_sim: Simulator, step: int) -> None:
        if step >= OPENS_AT and not doors["room1"]:
            doors["room1"] = True
            opened_at.append(clock.now())

    async def door_wishes() -> dict[str, bool]:
        return dict(doors)

    worker = RobotWorker(
        WORLD,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None, stall_notice_s=30.0),
        speed=0.0,
        door_wishes=door_wishes,
        advance_time=clock.advance,
        on_step=on_step,
        on_stall=partial(record_stall, store),
    )
    view = await queue.submit(
        Actor(owner.id, owner.role),
        from_room="room2",
        to_room="room1",
        deadline=clock.now() + timedelta(minutes=30),
    )
    stop = asyncio.Event()
    task = asyncio.create_task(worker.run(stop))
    try:
        for _ in range(20_000):  # bounded: the worker runs in between
            if (await queue.get(Actor(owner.id, owner.role), view.id)).status.is_terminal:
                break
            await asyncio.sleep(0.002)
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=30)
    done = await queue.get(Actor(owner.id, owner.role), view.id, events_limit=1000)
    assert done.status is DeliveryStatus.DONE
    stalls = [e for e in done.events if e.kind == "stalled"]
    assert len(stalls) == 1, [e.kind for e in done.events]
    assert stalls[0].data["room"] == "room1"
    assert 30.0 <= stalls[0].data["waited_s"] < 31.0
    assert opened_at and stalls[0].at < opened_at[0]  # told while the door was still shut

    # the live feed turns the events into notices for the owner and the operators
    hub = EventHub()
    told: list[Notice] = []

    async def keep(notice: Notice) -> None:
        told.append(notice)

    queue_feed = QueueFeed(
        hub,
        lambda after: queue.events_since(after, limit=1000),
        partial(feed_reads.briefs, db),
        on_notice=keep,
    )
    async with hub.subscribe(lambda e: e.kind == NOTICE) as subscription:
        await queue_feed.read_once()
        published: list[LiveEvent] = []
        while not subscription.queue.empty():
            published.append(subscription.queue.get_nowait())
    kinds = [n.kind for n in told]
    assert kinds == [NoticeKind.PICKED_UP, NoticeKind.STALLED, NoticeKind.DELIVERED]
    assert [e.data["type"] for e in published] == ["picked_up", "stalled", "delivered"]
    assert all(e.for_user(owner.id, False) for e in published)
    assert all(e.for_user(999, True) for e in published)  # any operator
    assert not any(e.for_user(999, False) for e in published)  # another member: never
    assert "room1's closed door" in told[1].message and "waited 30 s" in told[1].message
    assert "on time by" in told[2].message


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_a_plan_past_the_deadline_tells_the_owner_the_operators_and_the_webhook_once(
    db: Database,
) -> None:
    clock = ManualClock(T0)
    store = SqlQueueStore(db)
    queue = QueueService(
        store, clock, PlannerSettings(mode=PlannerMode.OPTIMISE), rooms=WORLD.rooms
    )
    owner = await AccountService(db, clock).create_user("omar", "omar-pass-phrase-7", Role.MEMBER)
    actor = Actor(owner.id, owner.role)
    view = await queue.submit(
        actor, from_room="room3", to_room="room4", deadline=clock.now() + timedelta(seconds=20)
    )
    for _ in range(2):  # two decisions over the same plan: one notice
        a = await queue.claim("r1", "corridor")
        assert a is not None and a.delivery_id == view.id
        await queue.release("r1", a.delivery_id, a.lease_token)
    hub = EventHub()
    outbox = SqlWebhookOutbox(db)
    sender = WebhookSender(outbox, "http://127.0.0.1:9/hook", "whsec_" + "QUJD" * 8, clock)
    queue_feed = QueueFeed(
        hub,
        lambda after: queue.events_since(after, limit=1000),
        partial(feed_reads.briefs, db),
        on_notice=sender.enqueue,
    )
    async with hub.subscribe(lambda e: e.kind == NOTICE) as subscription:
        await queue_feed.read_once()
        published: list[LiveEvent] = []
        while not subscription.queue.empty():
            published.append(subscription.queue.get_nowait())
    assert [e.data["type"] for e in published] == ["at_risk"]
    (told,) = published
    assert told.for_user(owner.id, False) and told.for_user(999, True)
    assert not told.for_user(999, False)
    assert told.data["message"].startswith(f"#{view.id} is at risk: the plan delivers it to room4")
    assert told.data["data"]["late_by_s"] > 0
    assert [item.kind for item, *_ in await outbox.items()] == ["at_risk"]


def test_notice_rules() -> None:
    brief = DeliveryBrief(7, Order(1, "deliver", "room2", "room1", T0))

    def event(kind: str, **data: object) -> EventRecord:
        return EventRecord(1, 7, kind, T0 + timedelta(seconds=120), data, "r1", None)

    picked = notice_for(event("checkpoint", checkpoint=0), brief)
    assert picked is not None and picked.kind is NoticeKind.PICKED_UP
    assert notice_for(event("checkpoint", checkpoint=1), brief) is None
    go = DeliveryBrief(8, Order(1, "go", None, "room3", T0))
    assert notice_for(event("checkpoint", checkpoint=0), go) is None  # nothing is carried
    late = notice_for(event("done"), brief)
    assert late is not None and late.message == "#7 delivered to room1, late by 2 min"
    assert late.data["lateness_s"] == 120.0
    failed = notice_for(event("failed", reason="stuck in go_to_room"), brief)
    assert failed is not None and failed.message == "#7 failed: stuck in go_to_room"
    assert notice_for(event("claimed"), brief) is None
