"""Which ready tasks a claiming robot leaves to an idle robot nearer their pick-up."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from app.scheduler.sharing import (
    CLEARLY_CHEAPER_STEPS,
    IDLE_FRESH_S,
    RobotSeen,
    idle_rooms,
    left_for_chains,
    left_to_others,
)

NOW = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)

LEGS = {
    ("corridor", "room1"): 180.0,
    ("corridor", "room2"): 180.0,
    ("room1", "room2"): 300.0,
    ("room2", "room1"): 300.0,
    ("room3", "room1"): 240.0,
    ("room3", "room2"): 330.0,
}


def cost(room: str, pickup: str) -> float:
    return 0.0 if room == pickup else LEGS[(room, pickup)]


def test_a_task_from_another_idle_robots_room_is_left_to_it() -> None:
    left = left_to_others([(1, "room2"), (2, "room1")], "room1", {"r2": "room2"}, cost)
    assert left == {1: "r2"}  # 0 steps for r2 against 300 for the claimer; task 2 is ours


def test_each_idle_robot_counts_for_one_task_only() -> None:
    # Two tasks from room2 and one robot there: the second is the claimer's to take.
    left = left_to_others([(1, "room2"), (2, "room2")], "room1", {"r2": "room2"}, cost)
    assert left == {1: "r2"}


def test_the_cheapest_idle_robot_gets_the_task_then_the_next_one_the_next() -> None:
    idle = {"r3": "room3", "r2": "room2"}
    left = left_to_others([(1, "room2"), (2, "room1")], "corridor", idle, cost)
    # room2's task to r2 (0 < 180 − 100); room1's: r3 is 240 steps away, the claimer 180.
    assert left == {1: "r2"}


def test_only_a_clear_difference_counts() -> None:
    # corridor → room1 is 180 steps, room3 → room1 240: the idle robot is farther.
    assert left_to_others([(1, "room1")], "corridor", {"r3": "room3"}, cost) == {}
    # Exactly the margin apart is not clearly cheaper.
    near = {("corridor", "room2"): CLEARLY_CHEAPER_STEPS}
    assert (
        left_to_others(
            [(1, "room2")],
            "corridor",
            {"r2": "room2"},
            lambda a, b: 0.0 if a == b else near[(a, b)],
        )
        == {}
    )


def test_nothing_is_left_alone_without_a_room_or_without_a_pickup() -> None:
    assert left_to_others([(1, "room2")], "room1", {}, cost) == {}
    assert left_to_others([(1, "room2")], None, {"r2": "room2"}, cost) == {}
    assert left_to_others([(1, None)], "room1", {"r2": "room2"}, cost) == {}


def seen(robot: str, status: str, room: str | None, age_s: float | None) -> RobotSeen:
    return RobotSeen(robot, status, room, None if age_s is None else NOW - timedelta(seconds=age_s))


def test_idle_robots_are_parked_or_starting_fresh_free_and_placed() -> None:
    robots = [
        seen("r1", "parked", "room1", 0.0),  # the claimer itself
        seen("r2", "parked", "room2", 1.0),
        seen("r3", "starting", "room3", 2.0),
        seen("r4", "working", "room4", 0.0),
        seen("r5", "parked", "room4", IDLE_FRESH_S + 1.0),  # gone quiet: may be away
        seen("r6", "parked", None, 0.0),
        seen("r7", "parked", "room1", 0.0),  # holds a task (a lease)
        seen("r8", "parked", "room1", None),
    ]
    assert idle_rooms(robots, "r1", ["r7"], NOW) == {"r2": "room2", "r3": "room3"}


def test_a_task_where_a_busy_robots_delivery_ends_is_left_to_it_one_each() -> None:
    # r2 delivers to room2 and r3 to room4: the first room2 task is r2's next (no empty
    # leg); the second room2 task and the room1 task stay for the claimer.
    tasks = [(1, "room2"), (2, "room2"), (3, "room1"), (4, "room4")]
    left = left_for_chains(tasks, "room3", {"r2": "room2", "r3": "room4"})
    assert left == {1: "r2", 4: "r3"}


def test_the_claimers_own_room_is_never_left_and_it_never_stands_idle() -> None:
    assert left_for_chains([(1, "room2"), (2, "room1")], "room2", {"r2": "room2"}) == {}
    # every ready task would go to a robot still on its way: the claimer takes work
    assert left_for_chains([(1, "room2")], "room3", {"r2": "room2"}) == {}
    assert left_for_chains([(1, None), (2, "room1")], "room3", {}) == {}
