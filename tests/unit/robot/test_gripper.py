from __future__ import annotations

import math

from app.core.percept import GripperAction, MotorCommand
from app.robot import ObjectTruth, World

from .conftest import drive, place

GRIP = MotorCommand(0.0, 0.0, GripperAction.GRIP)
RELEASE = MotorCommand(0.0, 0.0, GripperAction.RELEASE)


def _parcel1(objects: tuple[ObjectTruth, ...]) -> tuple[float, float]:
    return objects[0].x, objects[0].y


def test_gripping_fails_out_of_reach(office: World) -> None:
    sim = place(office, 400.0, 1120.0, 0.0)  # parcel1's edge 75 mm ahead
    assert not sim.percept().object_in_reach
    result = sim.step(GRIP)
    assert result.grip is False
    assert not result.percept.holding


def test_gripping_succeeds_in_reach_and_the_object_travels_with_the_robot(office: World) -> None:
    sim = place(office, 400.0, 1120.0, 0.0)
    steps = 0
    while not sim.percept().object_in_reach:
        sim.step(MotorCommand(0.3, 0.3))
        steps += 1
        assert steps < 100
    result = sim.step(GRIP)
    assert result.grip is True and result.percept.holding
    assert sim.ground_truth().holding == "parcel1"
    before = _parcel1(sim.ground_truth().objects)
    start = sim.pose()
    drive(sim, -0.5, 0.5, 13)  # turn about 90° left
    drive(sim, 1.0, 1.0, 30)  # then 192 mm north-west-ish
    end = sim.pose()
    after = _parcel1(sim.ground_truth().objects)
    gap_before = math.dist(before, (start.x, start.y))
    gap_after = math.dist(after, (end.x, end.y))
    assert abs(gap_before - gap_after) < 1.0
    assert math.dist(after, before) > 150.0
    # Still in front of the robot.
    ahead = (after[0] - end.x) * math.cos(end.heading) + (after[1] - end.y) * math.sin(end.heading)
    assert ahead > 35.0
    assert sim.step(GRIP).grip is False  # holds one at a time
    released = sim.step(RELEASE)
    assert released.grip is True and not released.percept.holding
    drive(sim, -1.0, -1.0, 10)
    assert math.dist(_parcel1(sim.ground_truth().objects), after) < 5.0
    assert sim.ground_truth().objects[0].region == "room1"


def test_release_without_an_object_fails(office: World) -> None:
    sim = place(office, 750.0, 650.0, 0.0)
    assert sim.step(RELEASE).grip is False
