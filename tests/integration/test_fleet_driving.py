"""Several robots deliver at the same time in one office, each from its sensors only.

Ground truth judges the runs: each robot's gripped parcel must lie, released, inside
its destination room.  Budget: ``FLEET_BUDGET`` steps per robot (the slowest measured
robot of these runs needs about 800).
"""

from __future__ import annotations

import pytest

from app.robot import Pose, World, load_world
from app.robot.driver import deliver_fleet
from app.robot.fleet import Fleet

FLEET_BUDGET = 1200
"""Steps each robot may use for its delivery while the others deliver too."""


@pytest.fixture(scope="module")
def office() -> World:
    return load_world()


@pytest.mark.parametrize(
    ("starts", "tasks"),
    [
        # From both ends of the corridor, each on its own side of the office.
        (
            {"r1": "corridor_west", "r2": "corridor_east"},
            {"r1": ("room3", "room1"), "r2": ("room4", "room2")},
        ),
        # Paths that cross: r1 goes east to room4 while r2 goes west to room3.
        (
            {"r1": "corridor", "r2": "corridor_east"},
            {"r1": ("room1", "room4"), "r2": ("room2", "room3")},
        ),
    ],
)
def test_two_robots_each_deliver_a_different_pair_at_the_same_time(
    office: World, starts: dict[str, str | Pose], tasks: dict[str, tuple[str, str]]
) -> None:
    fleet = Fleet(office, seed=1, robots=starts)
    done = deliver_fleet(fleet, tasks, budget=FLEET_BUDGET, record=False)
    for robot_id, (src, dst) in tasks.items():
        delivery = done[robot_id]
        runs = [(r.module, r.steps, r.outcome.value) for r in delivery.run.runs]
        assert delivery.delivered, (robot_id, runs)
        assert delivery.steps <= 900, (robot_id, runs)
        # Ground truth: the parcel each robot fetched lies in its destination room.
        where = {o.name: o for o in fleet.ground_truth()[robot_id].objects}
        parcel = where[delivery.gripped or ""]
        assert (parcel.region, parcel.held) == (dst, False)
        assert delivery.gripped == f"parcel{office.rooms.index(src) + 1}"
    assert fleet.step_count == max(d.steps for d in done.values())
    # The robots ended in the rooms they delivered to, not stuck in each other's way.
    truth = fleet.ground_truth()
    assert {r: truth[r].region for r in tasks} == {r: dst for r, (_, dst) in tasks.items()}


def test_four_robots_deliver_at_once(office: World) -> None:
    fleet = Fleet(
        office,
        seed=1,
        robots={"r1": "corridor_west", "r2": "corridor_east", "r3": "room3", "r4": "room4"},
    )
    tasks = {
        "r1": ("room1", "room3"),
        "r2": ("room2", "room4"),
        "r3": ("room3", "room2"),
        "r4": ("room4", "room1"),
    }
    done = deliver_fleet(fleet, tasks, budget=FLEET_BUDGET, record=False)
    assert {r: d.delivered for r, d in done.items()} == dict.fromkeys(tasks, True)
    assert fleet.step_count <= 900


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_four_robots_reserving_doorways_cross_the_same_doors_both_ways(
    office: World, seed: int
) -> None:
    """room1 ↔ room3 and room2 ↔ room4 at once: each doorway is entered by one robot
    and left by another, one robot at a time; everyone delivers."""
    starts: dict[str, str | Pose] = {
        "r1": "corridor_west",
        "r2": "corridor_east",
        "r3": "corridor",
        "r4": "room3",
    }
    tasks = {
        "r1": ("room1", "room3"),
        "r2": ("room3", "room1"),
        "r3": ("room2", "room4"),
        "r4": ("room4", "room2"),
    }
    fleet = Fleet(office, seed=seed, robots=starts, door_reservations=True)
    done = deliver_fleet(fleet, tasks, budget=2000, record=False)
    for robot_id, (_, dst) in tasks.items():
        delivery = done[robot_id]
        runs = [(r.module, r.steps, r.outcome.value) for r in delivery.run.runs]
        assert delivery.delivered, (robot_id, runs)
        assert delivery.steps <= 1500, (robot_id, runs)
        where = {o.name: o for o in fleet.ground_truth()[robot_id].objects}
        assert where[delivery.gripped or ""].region == dst
