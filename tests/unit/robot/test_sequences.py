"""The robot's stand-alone runs read their module sequences from the default library."""

from __future__ import annotations

from app.robot.driver import delivery_calls, go_calls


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
