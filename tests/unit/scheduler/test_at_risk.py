"""At risk: told once when the plan passes a deadline, again only after it recovered."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime, timedelta

from app.scheduler.at_risk import needs_history, risk_events, was_at_risk
from app.scheduler.model import Delivery, DeliveryStatus, EventKind, EventRecord, Order
from app.scheduler.notices import DeliveryBrief, NoticeKind, notice_for

T0 = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
DEADLINE = T0 + timedelta(minutes=10)


def delivery(eta: datetime | None) -> Delivery:
    return Delivery(
        id=4,
        order=Order(
            user_id=1,
            command="fetch",
            from_room="room2",
            to_room="room1",
            deadline=DEADLINE,
        ),
        note=None,
        created_at=T0,
        status=DeliveryStatus.ACTIVE,
        updated_at=T0,
        eta_delivered_at=eta,
    )


def kinds(stored: datetime | None, new: datetime | None, history: bool = False) -> list[str]:
    d = delivery(stored)
    return [e.kind.value for e in risk_events({4: d}, {4: new}, T0, "r1", {4: history})]


LATE = DEADLINE + timedelta(seconds=90)
ON_TIME = DEADLINE - timedelta(seconds=30)


def test_becoming_at_risk_is_told_and_staying_at_risk_is_not() -> None:
    assert kinds(ON_TIME, LATE) == ["at_risk"]
    assert kinds(LATE, LATE + timedelta(seconds=60)) == []
    assert kinds(LATE, ON_TIME) == ["back_on_time"]
    assert kinds(ON_TIME, ON_TIME) == []
    assert kinds(ON_TIME, DEADLINE) == []  # arriving at the deadline is on time


def test_without_a_stored_estimate_the_events_say_what_it_was() -> None:
    assert kinds(None, LATE, history=False) == ["at_risk"]
    assert kinds(None, LATE, history=True) == []
    assert kinds(None, ON_TIME, history=True) == ["back_on_time"]
    assert kinds(None, ON_TIME, history=False) == []
    assert kinds(ON_TIME, None) == []  # no estimate: nothing to tell


def test_the_event_says_by_how_much_and_a_late_delivery_is_left_to_its_late_event() -> None:
    (event,) = risk_events({4: delivery(ON_TIME)}, {4: LATE}, T0, "r1", {})
    assert event.data["late_by_s"] == 90.0
    assert event.data["eta"] == LATE.isoformat()
    past = DEADLINE + timedelta(seconds=1)
    assert risk_events({4: delivery(ON_TIME)}, {4: LATE}, past, "r1", {}) == []


def test_history_is_read_only_for_deliveries_without_a_stored_estimate() -> None:
    deliveries = {4: delivery(None), 5: replace(delivery(ON_TIME), id=5)}
    assert needs_history(deliveries, {4: LATE, 5: LATE}, T0) == [4]
    assert needs_history(deliveries, {4: None}, T0) == []


def record(kind: EventKind, i: int) -> EventRecord:
    return EventRecord(i, 4, kind, T0, {}, "r1", None)


def test_was_at_risk_reads_the_latest_spell() -> None:
    assert not was_at_risk([])
    assert was_at_risk([record(EventKind.CLAIMED, 1), record(EventKind.AT_RISK, 2)])
    assert not was_at_risk([record(EventKind.AT_RISK, 1), record(EventKind.BACK_ON_TIME, 2)])


def test_an_at_risk_event_gives_a_notice_for_the_owner() -> None:
    brief = DeliveryBrief(4, Order(1, "fetch", "room2", "room1", DEADLINE))
    event = EventRecord(
        9, 4, EventKind.AT_RISK, T0, {"eta": LATE.isoformat(), "late_by_s": 240.0}, "r1", None
    )
    notice = notice_for(event, brief)
    assert notice is not None and notice.kind is NoticeKind.AT_RISK
    assert notice.user_id == 1 and notice.event_id == 9
    assert notice.message == "#4 is at risk: the plan delivers it to room1 4 min after its deadline"
    assert notice.to_json()["type"] == "at_risk"
    assert notice_for(replace(event, kind=EventKind.BACK_ON_TIME), brief) is None
