"""The positions a batch of submissions is answered with equal the full ranking's."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.scheduler.model import QueueEntry
from app.scheduler.service import Ranking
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
