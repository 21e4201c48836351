"""An office that is not the default one: other door colours and a fifth room.

``worlds/five_rooms.json`` is the default office with every door repainted (room1
magenta, room2 cyan, room3 yellow, room4 red — the default colour of room1) and a fifth
room, room5 behind a green door at the corridor's east end.  The robot knows the colours
only from the world file, so it delivers here only if the world's facts reach its
modules through the planner and the worker.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from app.experiments.runner import Scenario, TaskSpec, run_scenario
from app.robot.world import World, load_world

WORLD_FILE = Path(__file__).parent / "worlds" / "five_rooms.json"


@pytest.fixture(scope="module")
def five_rooms() -> World:
    return load_world(WORLD_FILE)


def test_the_world_differs_from_the_default_office(five_rooms: World) -> None:
    default = load_world()
    assert five_rooms.rooms == (*default.rooms, "room5")
    assert all(five_rooms.door_colour(room) != default.door_colour(room) for room in default.rooms)
    assert five_rooms.door_colour("room4") == default.door_colour("room1")


async def test_the_robot_delivers_by_the_worlds_colours_and_into_the_fifth_room(
    five_rooms: World,
) -> None:
    tasks = (
        TaskSpec(1, "room5", "room1", 6000),  # out of the new room, to a repainted door
        TaskSpec(2, "room2", "room5", 6000),  # into the new room
        TaskSpec(3, "room3", "room4", 6000),  # room4's door is red, room1's default colour
    )
    result = await run_scenario(
        Scenario("corridor", tasks), seed=2, world=five_rooms, step_limit=6000
    )
    assert result.completed
    outcome = {(t.from_room, t.to_room): (t.delivered, t.status) for t in result.tasks}
    assert outcome == {
        ("room5", "room1"): (True, "done"),
        ("room2", "room5"): (True, "done"),
        ("room3", "room4"): (True, "done"),
    }
    # each one a normal delivery's length (a few hundred steps), not a search that got lucky
    assert all(200 < t.steps < 1500 for t in result.tasks), [t.steps for t in result.tasks]
    # the robot believed what the world file says: it recognised room5 by its green door
    assert "room5" in {room for _step, room in result.stats.locations}
