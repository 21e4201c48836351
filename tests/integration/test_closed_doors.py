"""A closed door is black whatever its room: the robot waits only at its own target's.

The robot tells black doors apart by where it saw each door (odometry plus bearing and
range), never from ground truth; ground truth only judges the runs here.
"""

from __future__ import annotations

import math

import pytest

from app.experiments.runner import DoorEvent, Scenario, TaskSpec, run_scenario
from app.robot import Simulator, World
from app.robot.driver import deliver, run_module
from app.robot.world import parse_world, world_data

NEAR_ROOM1 = (200.0, 600.0)
"""A corridor spot 250 mm from room1's door, across the corridor from room3's."""

HEADINGS = (math.pi / 2, 0.8, 2.4, -2.4, 0.0)
"""Starting headings; the first four made the robot wait at room1's black door."""


def _office_with_start(x: float, y: float, heading: float) -> World:
    data = world_data()
    data["starts"]["by_room1"] = {"at": [x, y], "heading": heading}
    return parse_world(data, source="office+by_room1")


@pytest.mark.parametrize("heading", HEADINGS)
def test_target_room3_is_reached_without_waiting_at_room1s_closed_door(heading: float) -> None:
    world = _office_with_start(*NEAR_ROOM1, heading)
    sim = Simulator(world, seed=1, start="by_room1")
    sim.set_door("room1", False)
    run = run_module(sim, "go_to_room", {"room": "room3"}, budget=600)
    assert run.succeeded, (run.steps, run.outcome)
    assert run.blocked_steps == 0
    assert sim.ground_truth().region == "room3"
    assert run.steps < 400


def test_a_delivery_into_room3_passes_room1s_closed_door_by() -> None:
    world = _office_with_start(*NEAR_ROOM1, math.pi / 2)
    sim = Simulator(world, seed=2, start="by_room1")
    sim.set_door("room1", False)
    d = deliver(sim, "room4", "room3", budget=2000, record=False)
    assert d.delivered, [(r.module, r.steps, r.outcome) for r in d.run.runs]
    assert sum(r.blocked_steps for r in d.run.runs) == 0
    assert d.steps < 1200


async def test_six_deliveries_that_never_touch_closed_room1_are_all_done() -> None:
    pairs = [
        ("room3", "room2"),
        ("room2", "room4"),
        ("room4", "room3"),
        ("room3", "room4"),
        ("room2", "room3"),
        ("room4", "room2"),
    ]
    scenario = Scenario(
        "corridor",
        tuple(TaskSpec(i + 1, a, b, 20_000) for i, (a, b) in enumerate(pairs)),
        doors=(DoorEvent(0, "room1", False),),
    )
    # Seed 1 is the run in which room2→room3 used to stay active for ever.
    result = await run_scenario(scenario, seed=1, step_limit=6000)
    assert [(t.status, t.delivered) for t in result.tasks] == [("done", True)] * 6
    assert result.total_steps < 3500
