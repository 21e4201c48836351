"""The ranking against the reference loop; a batch's positions equal the full ranking's."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.scheduler.model import Delivery, DeliveryStatus, FeedbackKind, Order, QueueEntry
from app.scheduler.priority import (
    DispatchClass,
    dispatch_class,
    dispatch_order,
    priority_components,
)
from app.scheduler.ranking import Ranking, entry_of
from tests.unit.scheduler.test_priority import NOW, QUEUE, W, queues, rooms


def test_positions_of_the_hand_computed_queue() -> None:
    # dispatch order by P' (see test_priority): 4 (10.95), 3, 1, 2, 5, then 6 (held)
    positions = Ranking.positions_of(QUEUE, {2, 4, 6}, NOW, {"room2"}, W)
    assert {i: p[0] for i, p in positions.items()} == {4: 1, 2: 4, 6: 6}
    assert positions[4][1].total == pytest.approx(10.95)


@settings(max_examples=200, deadline=None)
@given(queues(), st.sets(rooms, max_size=2), st.data())
def test_positions_of_equals_the_full_ranking(
    queue: list[QueueEntry], robot_rooms: set[str], data: st.DataObject
) -> None:
    ids = [e.id for e in queue]
    wanted = data.draw(st.sets(st.sampled_from(ids)) if ids else st.just(set[int]()))
    full = Ranking.compute(queue, NOW, robot_rooms, W).positions()
    assert Ranking.positions_of(queue, wanted, NOW, robot_rooms, W) == {i: full[i] for i in wanted}


@settings(max_examples=300, deadline=None)
@given(queues(), st.sets(rooms, max_size=2), st.booleans())
def test_the_ranking_equals_the_reference_loop(
    queue: list[QueueEntry], robot_rooms: set[str], shuffled: bool
) -> None:
    # The ranking keeps columns and builds values on demand; every answer it gives must be
    # the plain per-task loop's (priority_components + dispatch_order), in id order or not.
    if shuffled:
        queue = list(reversed(queue))
    ranking = Ranking.compute(queue, NOW, robot_rooms, W)
    comps = priority_components(queue, NOW, robot_rooms, W)
    order = dispatch_order(queue, comps, NOW)
    assert ranking.order == order
    classes = [dispatch_class(e, NOW) for e in queue]
    assert ranking.ready() == [queue[i].id for i in order if classes[i] is DispatchClass.READY]
    positions = ranking.positions()
    expected = {queue[i].id: (pos, comps[i], classes[i]) for pos, i in enumerate(order, start=1)}
    assert len(positions) == len(expected)
    assert dict(positions.items()) == expected
    assert all(positions.get(i) == expected[i] for i in expected)
    assert 0 not in positions and positions.get(10_001) is None
    assert [ranking.component(i) for i in range(len(queue))] == comps
    assert [ranking.dispatch_class(i) for i in range(len(queue))] == classes


def test_entry_of_copies_the_ordering_fields() -> None:
    d = Delivery(
        id=7,
        order=Order(
            user_id=3,
            command="deliver",
            from_room="room1",
            to_room="room2",
            deadline=NOW,
        ),
        note=None,
        created_at=NOW,
        status=DeliveryStatus.QUEUED,
        updated_at=NOW,
        feedback=FeedbackKind.MINOR,
        late=True,
        checkpoint=0,
    )
    e = entry_of(d)
    assert (e.id, e.order) == (7, d.order)
    assert (e.order.user_id, e.order.from_room, e.order.to_room) == (3, "room1", "room2")
    assert (e.status, e.feedback, e.checkpoint, e.late) == (
        DeliveryStatus.QUEUED,
        FeedbackKind.MINOR,
        0,
        True,
    )
    assert (e.robot_id, e.hold_until, e.lease_expires_at, e.eta_delivered_at) == (None,) * 4
