"""Eq (3)-(4) with hand-computed numbers, and the vectorised form against the loop."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.scheduler.model import DeliveryStatus, FeedbackKind, Order, QueueEntry
from app.scheduler.priority import (
    DispatchClass,
    PriorityWeights,
    QueueArrays,
    dispatch_class,
    dispatch_order,
    dispatch_order_arrays,
    priority_arrays,
    priority_components,
)

NOW = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
W = PriorityWeights(alpha=1.0, beta=0.5, lam=0.3, critical_bonus=10.0, minor_penalty=-1.0)


def entry(
    task_id: int,
    due_s: float,
    from_room: str | None,
    feedback: FeedbackKind | None = None,
    *,
    status: DeliveryStatus = DeliveryStatus.QUEUED,
    hold_s: float | None = None,
) -> QueueEntry:
    return QueueEntry(
        id=task_id,
        order=Order(
            user_id=1,
            command="deliver",
            from_room=from_room,
            to_room="room1" if from_room != "room1" else "room2",
            deadline=NOW + timedelta(seconds=due_s),
        ),
        status=status,
        feedback=feedback,
        hold_until=None if hold_s is None else NOW + timedelta(seconds=hold_s),
        robot_id=None,
        lease_expires_at=None,
        checkpoint=-1,
        late=False,
    )


# Six open tasks, the robot in room2.  T_max = 1200 s, O_max = 5.
QUEUE = [
    entry(1, 600, "room1"),  # 1−600/1200 = 0.5;  0.5·(1−0/5) = 0.5             → 1.0
    entry(2, 1200, "room2"),  # 0;                  0.5·(1−1/5) = 0.4; +λ 0.3    → 0.7
    entry(3, -60, "room3"),  # overdue: t=0 → 1.0;  0.5·(1−2/5) = 0.3            → 1.3
    entry(4, 300, "room4", FeedbackKind.CRITICAL),  # 0.75; 0.2; +10             → 10.95
    entry(5, 900, "room1", FeedbackKind.MINOR),  # 0.25; 0.1; −1                 → −0.65
    entry(6, 1200, "room2", FeedbackKind.WAIT, status=DeliveryStatus.WAITING, hold_s=600),
    # held: 0; 0; +λ 0.3                                                         → 0.3
]


def test_hand_computed_components_and_dispatch_order() -> None:
    comps = priority_components(QUEUE, NOW, {"room2"}, W)
    totals = [c.total for c in comps]
    assert totals == pytest.approx([1.0, 0.7, 1.3, 10.95, -0.65, 0.3])
    assert [c.deadline for c in comps] == pytest.approx([0.5, 0.0, 1.0, 0.75, 0.25, 0.0])
    assert [c.order for c in comps] == pytest.approx([0.5, 0.4, 0.3, 0.2, 0.1, 0.0])
    assert [c.location for c in comps] == [0.0, 0.3, 0.0, 0.0, 0.0, 0.3]
    assert comps[2].remaining_s == 0.0  # overdue
    order = [QUEUE[i].id for i in dispatch_order(QUEUE, comps, NOW)]
    # Critical first, then the overdue one, …, Minor last among the ready, held at the end
    assert order == [4, 3, 1, 2, 5, 6]
    assert dispatch_class(QUEUE[5], NOW) is DispatchClass.HELD
    # after the hold timeout the Wait task is ready again (f = 0)
    later = NOW + timedelta(seconds=601)
    assert dispatch_class(QUEUE[5], later) is DispatchClass.READY


def test_location_term_is_per_robot() -> None:
    in_room1 = priority_components(QUEUE, NOW, {"room1"}, W)
    assert [c.location for c in in_room1] == [0.3, 0.0, 0.0, 0.0, 0.3, 0.0]
    nowhere = priority_components(QUEUE, NOW, set(), W)
    assert all(c.location == 0.0 for c in nowhere)


def test_guards_when_all_overdue_and_alone() -> None:
    (lone,) = priority_components([entry(1, -5, "room1")], NOW, set(), W)
    assert (lone.deadline, lone.order, lone.total) == (1.0, 0.5, 1.5)


def test_critical_beats_any_normal_task() -> None:
    # the best normal P' is α + β + λ = 1.8; a Critical task with the worst terms: 0 + 0 + 10
    queue = [entry(1, -1, "room1"), entry(2, 1000, "room3", FeedbackKind.CRITICAL)]
    comps = priority_components(queue, NOW, {"room1"}, W)
    assert comps[0].total == pytest.approx(1.8)
    assert comps[1].total == pytest.approx(10.0)
    assert [queue[i].id for i in dispatch_order(queue, comps, NOW)] == [2, 1]


def test_vectorised_matches_hand_computed_queue() -> None:
    arrays = QueueArrays.from_entries(QUEUE)
    comps = priority_arrays(arrays, NOW, {"room2"}, W)
    assert comps.total.tolist() == pytest.approx([1.0, 0.7, 1.3, 10.95, -0.65, 0.3])
    assert arrays.ids[dispatch_order_arrays(arrays, comps)].tolist() == [4, 3, 1, 2, 5, 6]


rooms = st.sampled_from(["room1", "room2", "room3", "room4", "corridor"])
feedbacks = st.sampled_from([None, FeedbackKind.WAIT, FeedbackKind.CRITICAL, FeedbackKind.MINOR])
statuses = st.sampled_from(
    [
        DeliveryStatus.QUEUED,
        DeliveryStatus.WAITING,
        DeliveryStatus.NEEDS_INPUT,
        DeliveryStatus.ACTIVE,
    ]
)


@st.composite
def queues(draw: st.DrawFn) -> list[QueueEntry]:
    ids = draw(st.lists(st.integers(1, 10_000), unique=True, max_size=40))
    result = []
    for task_id in ids:
        status = draw(statuses)
        robot = draw(st.sampled_from([None, "r1"])) if status is DeliveryStatus.ACTIVE else None
        lease = draw(st.integers(-100, 100)) if robot else None
        base = entry(
            task_id,
            draw(st.integers(-3600, 3600)),
            draw(st.one_of(st.none(), rooms)),
            draw(feedbacks),
            status=status,
            hold_s=draw(st.one_of(st.none(), st.integers(-100, 100))),
        )
        result.append(_with_robot(base, robot, lease))
    return result


def _with_robot(e: QueueEntry, robot: str | None, lease: int | None) -> QueueEntry:
    return replace(
        e,
        robot_id=robot,
        lease_expires_at=None if lease is None else NOW + timedelta(seconds=lease),
    )


@settings(max_examples=200, deadline=None)
@given(queues(), st.sets(rooms, max_size=2))
def test_vectorised_equals_the_plain_loop(queue: list[QueueEntry], robot_rooms: set[str]) -> None:
    loop = priority_components(queue, NOW, robot_rooms, W)
    arrays = QueueArrays.from_entries(queue)
    vec = priority_arrays(arrays, NOW, robot_rooms, W)
    for i, c in enumerate(loop):
        assert vec.at(i) == c
        assert DispatchClass(int(vec.dispatch_class[i])) is dispatch_class(queue[i], NOW)
    assert np.array_equal(
        dispatch_order_arrays(arrays, vec), np.asarray(dispatch_order(queue, loop, NOW))
    )
