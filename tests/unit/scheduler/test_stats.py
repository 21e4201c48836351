"""Statistics of a window, from plain records: the numbers a team would check by hand."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from app.scheduler.errors import ValidationFailed
from app.scheduler.stats import DeliveryRecord, StatusChange, check_window, compute, quantile

T0 = datetime(2026, 3, 2, 9, 0, tzinfo=UTC)


def at(minutes: float) -> datetime:
    return T0 + timedelta(minutes=minutes)


def delivered(
    start: float, took: float, *, late: bool = False, pair=("room2", "room1")
) -> DeliveryRecord:
    return DeliveryRecord(
        pair[0], pair[1], at(start), at(start + 30), "done", at(start + took), late
    )


def test_figures_of_a_two_hour_window() -> None:
    deliveries = [
        delivered(0, 4),
        delivered(10, 6),
        delivered(20, 8, late=True),
        delivered(30, 10, pair=("room4", "room3")),
        DeliveryRecord("room2", "room1", at(40), at(70), "failed", at(45), False),
        DeliveryRecord(None, "room3", at(50), at(80), "cancelled", at(51), False),
    ]
    changes = [
        StatusChange("r1", "parked", at(-60)),  # before the window: parked at its start
        StatusChange("r1", "working", at(0)),
        StatusChange("r1", "waiting_at_door", at(30)),
        StatusChange("r1", "working", at(36)),
        StatusChange("r1", "parked", at(60)),
    ]
    s = compute(deliveries, changes, at(0), at(120))
    assert (s.submitted, s.delivered, s.failed, s.cancelled) == (6, 4, 1, 1)
    assert s.on_time_rate == 0.75
    assert s.median_delivery_s == 7 * 60  # between 6 and 8 minutes
    assert s.p90_delivery_s == pytest.approx(9.4 * 60)
    assert s.deliveries_per_hour == 2.0
    (r1,) = s.robots
    assert (r1.working, r1.waiting, r1.parked) == (0.45, 0.05, 0.5)
    assert r1.known_s == 7200
    assert s.room_pairs[0] == ("room2", "room1", 4)
    assert ("", "room3", 1) in s.room_pairs


def test_an_empty_window_measures_nothing() -> None:
    s = compute([], [], at(0), at(60))
    assert s.on_time_rate is None and s.median_delivery_s is None and s.robots == ()


def test_quantile_matches_numpys_default() -> None:
    values = [1.0, 2.0, 4.0, 8.0, 16.0]
    assert [quantile(values, q) for q in (0.0, 0.5, 0.9, 1.0)] == [1.0, 4.0, 12.8, 16.0]


@pytest.mark.parametrize(
    ("since", "until", "field"),
    [
        (at(0), at(0), "until"),
        (at(10), at(0), "until"),
        (datetime(2026, 1, 1), at(0), "since"),
        (at(0) - timedelta(days=400), at(0), "since"),
    ],
)
def test_a_window_that_cannot_be_measured_names_its_field(
    since: datetime, until: datetime, field: str
) -> None:
    with pytest.raises(ValidationFailed) as refused:
        check_window(since, until)
    assert refused.value.field == field
