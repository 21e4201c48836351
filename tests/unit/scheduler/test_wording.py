"""Plain language: the sentences a user reads about a delivery, from a scripted robot."""

from __future__ import annotations

from collections.abc import Callable
from datetime import timedelta

from app.core.clock import ManualClock
from app.scheduler.model import FeedbackKind
from app.scheduler.ports import QueueStore
from app.scheduler.wording import ordinal, position_reason, status_text
from tests.unit.scheduler.queue_contract import run_module
from tests.unit.scheduler.support import MEMBER_A, MEMBER_B, in_, make_service


def test_ordinals() -> None:
    assert [ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 101, 111)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "101st", "111th",
    ]  # fmt: skip


async def test_a_delivery_told_step_by_step(
    store_factory: Callable[[], QueueStore], clock: ManualClock
) -> None:
    service = make_service(store_factory(), clock)
    view = await service.submit(
        MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
    )
    assert status_text(view) == "next for the robot"
    a = await service.claim("r1", "corridor", lease_s=3600)
    room: str | None = "corridor"
    told = []
    while a is not None:
        told.append(status_text(await service.get(MEMBER_A, view.id)))
        clock.advance(10)
        a, room = await run_module(service, a, room)
    assert told == [
        "on its way to room2 to pick up",  # navigate
        "on its way to room2 to pick up",  # go_to_room room2
        "looking for the object in room2",
        "on its way to room1 with the object",
        "on its way to room1 with the object",
        "putting the object down in room1",
    ]
    done = await service.get(MEMBER_A, view.id)
    assert status_text(done) == "delivered to room1 at 09:01 UTC, on time by 9 min"
    waiting = await service.submit(
        MEMBER_A, from_room="room3", to_room="room1", deadline=in_(clock, 600)
    )
    b = await service.claim("r1", "room1", lease_s=3600)
    assert b is not None and b.delivery_id == waiting.id
    b, room = await run_module(service, b, "room1")  # navigate: now at room3's door
    assert b is not None and b.params == {"room": "room3"}
    active = await service.get(MEMBER_A, waiting.id)
    since = clock.now() - timedelta(seconds=40)
    assert (
        status_text(active, door_wait_since=since)
        == f"waiting for room3's door since {since:%H:%M} UTC"
    )


async def test_why_each_stands_where_it_does(
    store_factory: Callable[[], QueueStore], clock: ManualClock
) -> None:
    service = make_service(store_factory(), clock, mode="paper")
    late = await service.submit(
        MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3000)
    )
    soon = await service.submit(
        MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 300)
    )
    items = await service.queue()
    assert [i.delivery_id for i in items] == [soon.id, late.id]
    assert position_reason(items[0], None) == "1st: first in line"
    assert position_reason(items[1], items[0]) == f"2nd: #{soon.id} is due sooner"
    await service.feedback(MEMBER_A, late.id, FeedbackKind.CRITICAL)
    items = await service.queue()
    assert position_reason(items[0], None) == "1st: it is marked Critical"
    assert position_reason(items[1], items[0]) == f"2nd: #{late.id} is marked Critical"
    await service.feedback(MEMBER_A, late.id, FeedbackKind.WAIT)
    items = await service.queue()
    held = next(i for i in items if i.delivery_id == late.id)
    assert position_reason(held, items[held.position - 2]).startswith("2nd: held by Wait")
