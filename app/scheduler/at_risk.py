"""At risk: the optimiser's plan puts a delivery's arrival past its deadline.

Pure: :func:`risk_events` compares each planned arrival with its deadline and gives an
``at_risk`` event when a delivery becomes at risk and a ``back_on_time`` event when it
recovers, so that the owner and the operators are told once per spell
(:mod:`app.scheduler.notices`).  Whether a delivery was at risk before comes from its
previously stored estimate, or, when it has none (new to the plan, or cleared), from
its latest ``at_risk`` / ``back_on_time`` event (``was_at_risk``).
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime

from app.scheduler.model import Delivery, EventKind, EventRecord, NewEvent


def was_at_risk(events: list[EventRecord]) -> bool:
    """Whether the latest of a delivery's ``at_risk`` / ``back_on_time`` events (oldest
    first) is ``at_risk``."""
    for record in reversed(events):
        if record.kind == EventKind.AT_RISK:
            return True
        if record.kind == EventKind.BACK_ON_TIME:
            return False
    return False


def risk_events(
    deliveries: Mapping[int, Delivery],
    etas: Mapping[int, datetime | None],
    now: datetime,
    robot_id: str,
    history: Mapping[int, bool],
) -> list[NewEvent]:
    """The ``at_risk`` / ``back_on_time`` events the new estimates ``etas`` (delivery id
    → planned arrival) give.  ``history`` holds :func:`was_at_risk` of the deliveries
    :func:`needs_history` names (the others have a stored estimate)."""
    events: list[NewEvent] = []
    for delivery_id, eta in etas.items():
        d = deliveries.get(delivery_id)
        if d is None or eta is None or now > d.order.deadline:
            continue  # no estimate, or already late (the ``late`` event says so)
        at_risk = eta > d.order.deadline
        if d.eta_delivered_at is not None:
            before = d.eta_delivered_at > d.order.deadline
        else:
            before = history.get(delivery_id, False)
        if at_risk == before:
            continue
        data = {"eta": eta.isoformat(), "deadline": d.order.deadline.isoformat()}
        if at_risk:
            late_by = round((eta - d.order.deadline).total_seconds(), 3)
            events.append(
                NewEvent(
                    delivery_id,
                    EventKind.AT_RISK,
                    now,
                    {**data, "late_by_s": late_by},
                    robot_id=robot_id,
                )
            )
        else:
            events.append(
                NewEvent(delivery_id, EventKind.BACK_ON_TIME, now, data, robot_id=robot_id)
            )
    return events


def needs_history(
    deliveries: Mapping[int, Delivery], etas: Mapping[int, datetime | None], now: datetime
) -> list[int]:
    """The deliveries whose earlier state :func:`risk_events` must learn from their events
    (an estimate now, none stored, deadline still ahead)."""
    return [
        i
        for i, eta in etas.items()
        if eta is not None
        and (d := deliveries.get(i)) is not None
        and d.eta_delivered_at is None
        and now <= d.order.deadline
    ]


__all__ = ["needs_history", "risk_events", "was_at_risk"]
