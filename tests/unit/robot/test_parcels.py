"""Parcels as world actions (users put them down and take them away) and the driver's step."""

from __future__ import annotations

import pytest

from app.core.percept import MotorCommand
from app.robot import Simulator, World
from app.robot.driver import ModuleSession, run_module
from app.robot.sim import ParcelError

from .conftest import drive


def test_placing_a_parcel_where_one_lies_is_a_no_op(office: World) -> None:
    sim = Simulator(office, seed=1)
    assert sim.place_parcel("room1") == "parcel1"
    assert sim.object_ids() == ("parcel1", "parcel2", "parcel3", "parcel4")


def test_a_collected_parcel_leaves_and_a_new_one_can_be_put_at_the_spot(office: World) -> None:
    sim = Simulator(office, seed=1)
    sim.collect("parcel1")
    assert "parcel1" not in sim.object_ids()
    assert sim.place_parcel("room1") == "parcel5"
    new = {o.name: o for o in sim.ground_truth().objects}["parcel5"]
    assert (new.x, new.y, new.region) == (520.0, 1120.0, "room1")
    assert sim.place_parcel("room1") == "parcel5"


def test_parcel_actions_name_what_is_wrong(office: World) -> None:
    sim = Simulator(office, seed=1)
    with pytest.raises(ParcelError, match="corridor"):
        sim.place_parcel("corridor")
    with pytest.raises(ParcelError, match="parcel9"):
        sim.collect("parcel9")


def test_a_snapshot_carries_placed_and_collected_parcels(office: World) -> None:
    sim = Simulator(office, seed=4, start="room1")
    sim.collect("parcel1")
    sim.collect("parcel3")
    sim.place_parcel("room1")
    drive(sim, 0.5, 0.5, 20)
    copy = Simulator.restore(office, sim.snapshot())
    assert copy.object_ids() == sim.object_ids() == ("parcel2", "parcel4", "parcel5")
    assert copy.place_parcel("room3") == sim.place_parcel("room3") == "parcel6"
    # Toward room1's new parcel and into it: both copies push it alike.
    for _ in range(150):
        a = sim.step(MotorCommand(0.6, 0.55))
        b = copy.step(MotorCommand(0.6, 0.55))
        assert a == b
    assert sim.ground_truth() == copy.ground_truth()


def test_a_session_step_is_one_simulator_step(office: World) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    session = ModuleSession(sim, "go_to_room", {"room": "room2"})
    first = session.step()
    assert first.step == sim.step_count == 1
    assert first.result.percept is sim.percept()
    assert session.timeline == [
        (1, first.control.module, first.control.behaviour, "corridor", "corridor")
    ]


def test_navigate_succeeds_at_once_in_the_corridor(office: World) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    run = run_module(sim, "navigate", budget=100)
    assert run.succeeded and run.steps == 1
    assert run.timeline[0][2] is None  # the stop that reports the goal


def test_navigate_brings_the_robot_out_of_a_room_into_the_corridor(office: World) -> None:
    sim = Simulator(office, seed=1, start="room3")
    run = run_module(sim, "navigate", budget=600)
    assert run.succeeded, run.outcome
    assert sim.ground_truth().region == "corridor"
    assert run.steps < 300


def test_two_deliveries_from_one_room_each_get_their_own_parcel(office: World) -> None:
    sim = Simulator(office, seed=1)
    first = sim.place_parcel("room1", claim="delivery-1")
    second = sim.place_parcel("room1", claim="delivery-2")
    assert first == "parcel1" and second == "parcel5"
    # Asking again for either delivery finds its own parcel, nothing more is put down.
    assert sim.place_parcel("room1", claim="delivery-2") == "parcel5"
    assert sim.place_parcel("room1", claim="delivery-1") == "parcel1"
    where = {o.name: o for o in sim.ground_truth().objects}
    a, b = where["parcel1"], where["parcel5"]
    assert a.region == b.region == "room1"
    # Side by side under the light, not on top of each other (radius 10 mm each).
    assert 20.0 < ((a.x - b.x) ** 2 + (a.y - b.y) ** 2) ** 0.5 <= 30.0


def test_a_parcel_claim_survives_a_snapshot(office: World) -> None:
    sim = Simulator(office, seed=1)
    sim.place_parcel("room1", claim="delivery-1")
    restored = Simulator.restore(office, sim.snapshot())
    assert restored.place_parcel("room1", claim="delivery-2") == "parcel5"
