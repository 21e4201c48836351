"""Set aside at a closed door: back to the queue, not claimed while the door stays
closed, taken up again when it opens."""

from __future__ import annotations

from datetime import UTC, datetime

from app.core.clock import ManualClock
from app.scheduler.fake import InMemoryQueueStore
from app.scheduler.model import DeliveryStatus, EventKind, EventRecord
from app.scheduler.stalls import set_aside_room
from app.scheduler.views import DoorBlocked
from app.scheduler.wording import status_text
from tests.unit.scheduler.queue_contract import run_module
from tests.unit.scheduler.support import (
    MEMBER_A,
    MEMBER_B,
    OPERATOR,
    default_library,
    in_,
    make_service,
)

T0 = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)


def record(i: int, kind: EventKind, **data: object) -> EventRecord:
    return EventRecord(i, 4, kind, T0, data, "r1", None)


def test_set_aside_holds_while_its_door_is_closed_and_ends_when_taken_up() -> None:
    aside = [record(1, EventKind.CLAIMED), record(2, EventKind.SET_ASIDE, room="room1")]
    assert set_aside_room(aside, {"room1"}) == "room1"
    assert set_aside_room(aside, {"room3"}) is None  # that door opened
    assert set_aside_room([*aside, record(3, EventKind.CLAIMED)], {"room1"}) is None
    assert set_aside_room([record(1, EventKind.CLAIMED)], {"room1"}) is None


async def test_an_empty_handed_robot_sets_the_delivery_aside_and_works_on_another() -> None:
    clock = ManualClock(T0)
    store = InMemoryQueueStore(default_library(), seeded_at=T0)
    service = make_service(store, clock)
    blocked = await service.submit(
        MEMBER_A, from_room="room1", to_room="room2", deadline=in_(clock, 600)
    )
    other = await service.submit(
        MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 1800)
    )
    a = await service.claim("r1", "corridor")
    assert a is not None and a.delivery_id == blocked.id
    a, room = await run_module(service, a, "corridor")  # navigate
    assert a is not None and a.module == "go_to_room" and a.params["room"] == "room1"
    store.set_door("room1", False)
    since = clock.now()
    for _ in range(6):  # the worker's heartbeats keep the lease while it waits
        clock.advance(20)
        await service.heartbeat("r1", a.delivery_id, a.lease_token)
    directive = await service.report(
        "r1", a.delivery_id, a.lease_token, DoorBlocked("room1", since, room)
    )
    nxt = directive.assignment
    assert nxt is not None and nxt.delivery_id == other.id  # other work, at once
    aside = await service.get(OPERATOR, blocked.id)
    assert aside.status is DeliveryStatus.QUEUED and aside.delivery.robot_id is None
    (event,) = [e for e in aside.events if e.kind == "set_aside"]
    assert event.data["room"] == "room1" and event.data["waited_s"] == 120.0
    assert status_text(aside, set_aside_at="room1") == "set aside: room1's door is closed"
    # the other robot may not take it either while the door stays closed
    assert await service.claim("r2", "corridor") is None
    store.set_door("room1", True)
    again = await service.claim("r2", "corridor")
    assert again is not None and again.delivery_id == blocked.id
    assert (await service.get(OPERATOR, blocked.id)).status is DeliveryStatus.ACTIVE
