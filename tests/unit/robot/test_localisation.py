from __future__ import annotations

import math

from app.core.percept import DoorSighting, MotorCommand
from app.robot import Simulator, World
from app.robot.localisation import RoomTracker

from .conftest import drive, place

NORTH = math.pi / 2


def _beliefs(sim: Simulator, left: float, right: float, steps: int) -> list[str | None]:
    return [sim.step(MotorCommand(left, right)).percept.believed_room for _ in range(steps)]


def test_driving_through_room1s_door_and_back_toggles_the_belief(office: World) -> None:
    sim = Simulator(office, seed=2, start="corridor")
    assert sim.percept().believed_room == "corridor"
    # From the corridor start (750, 650) facing east: turn round, drive west to x=300.
    drive(sim, -1.0, 1.0, 13)  # ~180°
    heading = sim.pose().heading
    assert abs(abs(heading) - math.pi) < 0.1
    drive(sim, 1.0, 1.0, 70)  # 448 mm west
    drive(sim, 0.5, -0.5, 13)  # ~90° right: facing north, at room1's door
    assert abs(sim.pose().heading - NORTH) < 0.15
    assert sim.percept().doors[0].colour == "red"
    inward = _beliefs(sim, 0.8, 0.8, 60)
    assert sim.ground_truth().region == "room1"
    assert inward[0] == "corridor" and inward[-1] == "room1"
    # The belief changed once, after the robot was through.
    switch = inward.index("room1")
    assert all(b == "corridor" for b in inward[:switch])
    drive(sim, 1.0, -1.0, 13)  # face the door from inside
    outward = _beliefs(sim, 0.8, 0.8, 45)
    assert sim.ground_truth().region == "corridor"
    assert outward[0] == "room1" and outward[-1] == "corridor"


def test_stopping_at_a_closed_door_keeps_the_belief(office: World) -> None:
    sim = place(office, 300.0, 650.0, NORTH)
    sim.tracker = RoomTracker(office.colour_to_room(), belief="corridor")
    sim.set_door("room1", False)
    beliefs = _beliefs(sim, 0.8, 0.8, 60)
    assert set(beliefs) == {"corridor"}


def test_approaching_a_door_and_turning_away_keeps_the_belief(office: World) -> None:
    sim = place(office, 300.0, 650.0, NORTH)
    sim.tracker = RoomTracker(office.colour_to_room(), belief="corridor")
    beliefs = _beliefs(sim, 0.8, 0.8, 10) + _beliefs(sim, 1.0, -1.0, 13) + _beliefs(sim, 1, 1, 20)
    assert set(beliefs) == {"corridor"}
    assert sim.ground_truth().region == "corridor"


def test_an_unknown_robot_learns_it_is_in_the_corridor_from_two_colours(office: World) -> None:
    sim = Simulator(office, seed=2, start="corridor_west", tell_start=False)
    assert sim.percept().believed_room == "corridor"  # red and blue are both in view
    blind = RoomTracker(office.colour_to_room())
    assert blind.belief is None
    one = (DoorSighting("red", 0.3, 0.1, 0.2),)
    assert blind.update(one, (0.0,) * 8, MotorCommand.stop()) is None
    two = (*one, DoorSighting("green", -0.3, 0.1, 0.2))
    assert blind.update(two, (0.0,) * 8, MotorCommand.stop()) == "corridor"


def test_tracker_state_round_trips(office: World) -> None:
    tracker = RoomTracker(office.colour_to_room(), belief="room3")
    tracker.update((DoorSighting("blue", 0.0, 0.9, 1.0),), (0.0,) * 8, MotorCommand(1, 1))
    copy = RoomTracker(office.colour_to_room())
    copy.load_state(tracker.state())
    assert copy.state() == tracker.state()
    assert copy.belief == "room3"


def _false_exit(tracker: RoomTracker) -> None:
    """A passage out of room1 as the tracker sees it: its red door large ahead, then gone
    while the robot drives on (another robot in the doorway can hide it so)."""
    ir = (0.0,) * 8
    tracker.update((DoorSighting("red", 0.0, 0.9, 1.0),), ir, MotorCommand(1, 1))
    for _ in range(12):
        tracker.update((), ir, MotorCommand(1, 1))


def _spin(
    tracker: RoomTracker, doors: tuple[DoorSighting, ...], steps: int, turn: float = 1.0
) -> str | None:
    for _ in range(steps):
        tracker.update(doors, (0.0,) * 8, MotorCommand(-turn, turn))  # 0.24 rad a step
    return tracker.belief


def test_turning_twice_seeing_only_the_exited_door_undoes_the_exit(office: World) -> None:
    tracker = RoomTracker(office.colour_to_room(), belief="room1")
    _false_exit(tracker)
    assert tracker.belief == "corridor"
    red = (DoorSighting("red", 0.2, 0.3, 0.4),)
    assert _spin(tracker, red, 30) == "corridor"  # one full turn and a bit: not yet
    assert _spin(tracker, red, 25) == "room1"  # two full turns, only red: still in room1
    # The state round-trips mid-check too.
    again = RoomTracker(office.colour_to_room(), belief="room1")
    _false_exit(again)
    _spin(again, red, 30)
    copy = RoomTracker(office.colour_to_room())
    copy.load_state(again.state())
    assert _spin(copy, red, 25) == "room1"


def test_a_second_colour_in_view_restarts_the_count(office: World) -> None:
    tracker = RoomTracker(office.colour_to_room(), belief="room1")
    _false_exit(tracker)
    red = (DoorSighting("red", 0.2, 0.3, 0.4),)
    _spin(tracker, red, 40)
    _spin(tracker, (DoorSighting("blue", 0.2, 0.3, 0.4),), 1)
    assert _spin(tracker, red, 40) == "corridor"  # 40 + 40 steps, but not in one go
    assert _spin(tracker, red, 15) == "room1"


def test_steering_to_and_fro_is_no_turn_round(office: World) -> None:
    """Steering at a door swings the heading both ways: that is not looking around."""
    tracker = RoomTracker(office.colour_to_room(), belief="room1")
    _false_exit(tracker)
    red = (DoorSighting("red", 0.2, 0.3, 0.4),)
    for _ in range(20):
        _spin(tracker, red, 5)
        _spin(tracker, red, 5, turn=-1.0)
    assert tracker.belief == "corridor"  # 200 steps, 48 rad of |turning|, net none
