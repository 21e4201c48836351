"""The robot's stand-alone runs read their module sequences from the default library."""

from __future__ import annotations

import pytest

from app.robot import Simulator, World
from app.robot.driver import ModuleRunner, RunOver, SequenceRunner, delivery_calls, go_calls


def test_the_robots_stand_alone_runs_use_the_library_sequence() -> None:
    assert delivery_calls("room2", "room1") == [
        ("navigate", {}),
        ("go_to_room", {"room": "room2"}),
        ("find_object", {}),
        ("navigate", {}),
        ("go_to_room", {"room": "room1"}),
        ("release_object", {}),
    ]
    assert go_calls("room3") == [("navigate", {}), ("go_to_room", {"room": "room3"})]


def test_driving_a_run_on_after_it_ended_raises_a_named_error(office: World) -> None:
    sim = Simulator(office, seed=11, start="room2")
    module = ModuleRunner(sim, "go_to_room", {"room": "room1"}, budget=0)
    sequence = SequenceRunner(sim, [], budget=10)
    assert module.done and sequence.done
    with pytest.raises(RunOver, match="module run is over"):
        module.decide()
    with pytest.raises(RunOver, match="sequence is over"):
        sequence.decide()
