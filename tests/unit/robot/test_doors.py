"""Door reservations: one robot at a time per doorway, first come first served."""

from __future__ import annotations

import json

import pytest

from app.core.percept import MotorCommand
from app.robot import load_world
from app.robot.doors import DoorReservations
from app.robot.fleet import Fleet


def test_the_first_to_ask_passes_and_the_next_waits_until_it_lets_go() -> None:
    doors = DoorReservations(release_ticks=0)
    assert doors.update({"r1": "room1", "r2": None}) == {"r1": True, "r2": True}
    assert doors.update({"r1": "room1", "r2": "room1"}) == {"r1": True, "r2": False}
    assert (doors.holder("room1"), doors.waiting("room1")) == ("r1", ("r2",))
    # r1 is through: it asks for nothing; the doorway goes to r2 in the same tick.
    assert doors.update({"r1": None, "r2": "room1"}) == {"r1": True, "r2": True}
    assert (doors.holder("room1"), doors.waiting("room1")) == ("r2", ())


def test_a_request_that_pauses_for_a_few_ticks_keeps_the_doorway() -> None:
    doors = DoorReservations(release_ticks=3)
    doors.update({"r1": "room1"})
    for _ in range(3):
        assert doors.update({"r1": None, "r2": "room1"})["r2"] is False
    assert doors.holder("room1") == "r1"
    assert doors.update({"r1": "room1", "r2": "room1"}) == {"r1": True, "r2": False}
    for _ in range(4):
        doors.update({"r1": None, "r2": "room1"})
    assert doors.holder("room1") == "r2"


def test_queue_is_first_come_first_served() -> None:
    doors = DoorReservations()
    doors.update({"r1": "room2"})
    doors.update({"r1": "room2", "r3": "room2"})
    doors.update({"r1": "room2", "r3": "room2", "r2": "room2"})
    assert doors.waiting("room2") == ("r3", "r2")
    # Asking for another doorway gives up the first: r1's hold passes to r3.
    granted = doors.update({"r1": "room4", "r2": "room2", "r3": "room2"})
    assert granted == {"r1": True, "r2": False, "r3": True}
    assert (doors.holder("room2"), doors.holder("room4")) == ("r3", "r1")


def test_a_lease_runs_out_so_a_stuck_robot_cannot_hold_a_doorway_for_ever() -> None:
    doors = DoorReservations(lease_ticks=5)
    doors.update({"r1": "room1"})
    waited = 0
    while not doors.update({"r1": "room1", "r2": "room1"})["r2"]:
        waited += 1
        assert waited < 10
    assert waited == 4  # r1 held it for its lease, ticks 1-5; r2 has it from tick 6
    assert (doors.holder("room1"), doors.waiting("room1")) == ("r2", ("r1",))


def test_four_robots_two_doors_opposite_orders_never_deadlock() -> None:
    """r1, r2 want room1 then room2; r3, r4 room2 then room1.  Each passes a doorway in
    3 ticks once granted; everyone gets through both, one robot per doorway at a time."""
    doors = DoorReservations(release_ticks=0)
    plans = {"r1": ["room1", "room2"], "r2": ["room1", "room2"]}
    plans |= {"r3": ["room2", "room1"], "r4": ["room2", "room1"]}
    progress = dict.fromkeys(plans, 0)
    passed = {r: 0 for r in plans}
    ticks = 0
    while any(plans.values()):
        ticks += 1
        assert ticks < 20
        requests = {r: (p[0] if p else None) for r, p in plans.items()}
        granted = doors.update(requests)
        holders = [doors.holder(d) for d in ("room1", "room2")]
        assert len({h for h in holders if h}) == len([h for h in holders if h])
        for robot, door in requests.items():
            if door is None or not granted[robot]:
                continue
            progress[robot] += 1
            if progress[robot] == 3:
                plans[robot].pop(0)
                progress[robot] = 0
                passed[robot] += 1
    assert passed == {"r1": 2, "r2": 2, "r3": 2, "r4": 2}


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="lease_ticks"):
        DoorReservations(lease_ticks=0)


def test_a_fleet_answers_door_requests_in_the_next_percept() -> None:
    world = load_world()
    fleet = Fleet(
        world,
        seed=1,
        robots={"r1": "corridor_west", "r2": "corridor_east"},
        door_reservations=True,
    )
    assert fleet.percept("r1").door_granted is True
    ask = MotorCommand(0.0, 0.0, door_request="room1")
    results = fleet.step({"r1": ask, "r2": ask})
    assert (results["r1"].percept.door_granted, results["r2"].percept.door_granted) == (
        True,
        False,
    )
    assert fleet.percept("r2").door_granted is False
    # A one-robot fleet (as a solo robot) and a fleet with the setting off keep none.
    alone = Fleet(world, seed=1, robots={"r1": "corridor_west"})
    assert alone.step({"r1": ask})["r1"].percept.door_granted is None
    two = {"r1": "corridor_west", "r2": "corridor_east"}
    assert Fleet(world, seed=1, robots=two).percept("r2").door_granted is True
    off = Fleet(world, seed=1, robots=two, door_reservations=False)
    assert off.step({"r1": ask})["r1"].percept.door_granted is None


def test_a_fleet_snapshot_keeps_who_holds_and_who_waits() -> None:
    world = load_world()
    fleet = Fleet(world, seed=1, robots={"r1": "corridor_west", "r2": "corridor_east"})
    ask = MotorCommand(0.0, 0.0, door_request="room1")
    fleet.step({"r1": ask, "r2": ask})
    restored = Fleet.restore(world, json.loads(json.dumps(fleet.snapshot())))
    assert restored.percept("r2") == fleet.percept("r2")
    assert restored.percept("r2").door_granted is False
    # r1 lets go (after the 15 ticks a request is kept): r2 passes, in both fleets alike.
    lets_go = {"r1": MotorCommand(0.0, 0.0), "r2": ask}
    for _ in range(16):
        a, b = fleet.step(lets_go), restored.step(lets_go)
        assert a["r2"].percept == b["r2"].percept
    assert restored.percept("r2").door_granted is True
    assert restored.snapshot() == fleet.snapshot()
