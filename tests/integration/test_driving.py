"""The robot really delivers, driven by its behaviour modules from sensors only.

Ground truth (the simulator's true poses) only judges the runs: the parcel gripped
in the departure room must lie, released, inside the destination room.  Budgets are
the ones stated in docs/BEHAVIOUR.md ("Driving in the simulator").
"""

from __future__ import annotations

import math

import pytest

from app.behaviour import ModuleStatus
from app.robot import Simulator, World, load_world
from app.robot.driver import ModuleSession, RunOutcome, deliver, random_task, run_module

PAIR_BUDGET = 1500
"""Steps for one delivery from the corridor: the slowest measured pair needs ~800."""

ROOMS = ("room1", "room2", "room3", "room4")


@pytest.fixture(scope="module")
def office() -> World:
    return load_world()


def _door_distance(sim: Simulator, room: str) -> float:
    pose = sim.pose()
    return math.dist((pose.x, pose.y), sim.world.door(room).centre)


def test_room2_to_room1_is_delivered_in_a_few_hundred_steps(office: World) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    d = deliver(sim, "room2", "room1", budget=PAIR_BUDGET)
    assert d.delivered, [(r.module, r.steps, r.outcome) for r in d.run.runs]
    assert d.gripped == "parcel2"
    assert d.steps < 900
    assert [r.module for r in d.run.runs] == [
        "navigate",
        "go_to_room",
        "find_object",
        "navigate",
        "go_to_room",
        "release_object",
    ]
    parcel = {o.name: o for o in sim.ground_truth().objects}["parcel2"]
    assert parcel.region == "room1" and not parcel.held
    # Put down clear of the doorway: well inside the room, not in the door frame.
    door = office.door("room1")
    assert parcel.y - door.centre[1] > 80.0
    # The timeline has one row a step: (step, module, behaviour, believed, true region).
    assert len(d.run.timeline) == d.steps
    assert d.run.timeline[-1][3] == "room1" and d.run.timeline[-1][4] == "room1"


@pytest.mark.parametrize("from_room", ROOMS)
def test_every_room_pair_is_delivered_from_the_corridor(office: World, from_room: str) -> None:
    for to_room in ROOMS:
        if to_room == from_room:
            continue
        sim = Simulator(office, seed=1, start="corridor")
        d = deliver(sim, from_room, to_room, budget=PAIR_BUDGET, record=False)
        assert d.delivered, (from_room, to_room, [(r.module, r.steps) for r in d.run.runs])
        assert d.gripped == f"parcel{from_room[-1]}"


def test_the_same_seed_gives_the_same_delivery(office: World) -> None:
    runs = []
    for _ in range(2):
        sim = Simulator(office, seed=3, start="corridor")
        d = deliver(sim, "room4", "room3", budget=PAIR_BUDGET)
        runs.append((d.steps, d.run.timeline, sim.pose()))
    assert runs[0] == runs[1]


def test_robot_waits_at_the_closed_door_and_enters_once_it_opens(office: World) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    sim.set_door("room1", False)
    session = ModuleSession(sim, "go_to_room", {"room": "room1"})
    statuses = [session.step().status for _ in range(500)]
    # It found the black door and has been waiting in front of it.
    assert statuses[-100:].count(ModuleStatus.BLOCKED) >= 90
    trail = sim.trail[-100:]
    moved = max(math.dist(trail[0], p) for p in trail)
    assert moved < 15.0  # ~0 mm/s: 15 mm in 6.4 s
    assert _door_distance(sim, "room1") < office.door("room1").width
    assert sim.ground_truth().region == "corridor"
    sim.set_door("room1", True)
    for _ in range(300):
        if session.step().status is ModuleStatus.SUCCEEDED:
            break
    assert session.status is ModuleStatus.SUCCEEDED
    assert sim.ground_truth().region == "room1"
    assert session.steps < 700


def test_closed_destination_door_delays_the_delivery_but_it_completes(office: World) -> None:
    sim = Simulator(office, seed=2, start="corridor")
    sim.set_door("room1", False)
    first = deliver(sim, "room3", "room1", budget=900)
    assert not first.delivered and first.run.outcome is RunOutcome.EXHAUSTED
    assert first.run.runs[-1].module == "go_to_room"
    assert first.run.runs[-1].blocked_steps > 100
    assert sim.held_object() == "parcel3"
    sim.set_door("room1", True)
    rest = run_module(sim, "go_to_room", {"room": "room1"}, budget=400)
    assert rest.succeeded
    assert run_module(sim, "release_object", budget=100).succeeded
    where = {o.name: o.region for o in sim.ground_truth().objects}
    assert where["parcel3"] == "room1"


def test_a_parcel_is_picked_up_twice_from_the_same_room(office: World) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    first = deliver(sim, "room1", "room3", budget=PAIR_BUDGET)
    assert first.delivered and first.gripped == "parcel1"
    sim.collect("parcel1")  # the recipient takes it away
    second = deliver(sim, "room1", "room4", budget=PAIR_BUDGET)
    assert second.parcel == second.gripped == "parcel5"  # a new parcel under room1's light
    assert second.delivered
    assert "parcel1" not in sim.object_ids()


def test_a_robot_put_down_anywhere_works_out_where_it_is(office: World) -> None:
    pose, from_room, to_room = random_task(office, 1)
    sim = Simulator(office, seed=1, start=pose)
    assert sim.percept().believed_room is None
    d = deliver(sim, from_room, to_room, budget=3000, record=False)
    assert d.delivered
