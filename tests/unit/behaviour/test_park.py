"""Scripted percepts through *park*: which way it turns from a doorway.

Wheel commands are (left, right) fractions of top speed; a right turn has the right
wheel slower than the left.
"""

from __future__ import annotations

import pytest

from app.behaviour.module import ModuleStatus
from app.behaviour.park import ParkModule
from tests.unit.behaviour.percepts import door, percept


@pytest.mark.parametrize(("bearing", "turns_right"), [(0.3, True), (-0.3, False)])
def test_park_turns_away_from_the_side_a_doorway_is_on_and_keeps_that_way(
    bearing: float, turns_right: bool
) -> None:
    module = ParkModule()
    module.reset()
    near = percept(doors=(door("blue", bearing=bearing, width=0.5),), room="room3")
    gone = percept(room="room3")
    steps = [module.step(near), module.step(near)] + [module.step(gone) for _ in range(5)]
    for step in steps:
        assert step.behaviour == "turn_from_doorway"
        left, right = step.command.left, step.command.right
        # A turn towards the doorway swings the robot's side into the door post by it.
        assert (right < left) is turns_right
        assert left == -right


def test_park_by_a_wall_out_of_the_lamp_and_the_doorways_is_parked() -> None:
    module = ParkModule()
    module.reset()
    step = module.step(percept(ir=(0, 0, 0, 0, 0, 300, 0, 0), room="room3"))
    assert step.status is ModuleStatus.SUCCEEDED
