"""``bench/leg_gap.py`` splits a run's module steps into the limit's legs."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def leg_gap() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_leg_gap", ROOT / "bench" / "leg_gap.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def done(delivery: int, subtask: int, module: str, steps: int, room: str | None = None) -> Any:
    params = {} if room is None else {"room": room}
    return (
        delivery,
        "module_done",
        {"subtask": subtask, "module": module, "params": params, "steps": steps},
    )


def test_legs_of_a_run_with_a_chain_and_a_switch() -> None:
    events = [
        (None, "door_changed", {}),
        (1, "claimed", {}),
        done(1, 0, "navigate", 60),
        done(1, 0, "go_to_room", 150, "room1"),
        (1, "switched_out", {}),
        (2, "switched_in", {}),
        (2, "claimed", {}),
        done(2, 0, "navigate", 40),
        done(2, 0, "go_to_room", 100, "room3"),
        done(2, 0, "find_object", 90),
        done(2, 1, "navigate", 50),
        done(2, 1, "go_to_room", 200, "room2"),
        done(2, 1, "release_object", 20),
        (2, "done", {}),
        (1, "resumed", {}),  # starts its pick-up over: 210 steps wasted
        done(1, 0, "navigate", 70),
        done(1, 0, "go_to_room", 160, "room1"),
        done(1, 0, "find_object", 80),
        done(1, 1, "navigate", 50),
        done(1, 1, "go_to_room", 190, "room2"),
        done(1, 1, "release_object", 15),
        (1, "done", {}),
        (3, "claimed", {}),
        (3, "modules_skipped", {"subtask": 0}),  # the robot is in room2 already
        done(3, 0, "find_object", 30),
        done(3, 1, "navigate", 45),
        done(3, 1, "go_to_room", 180, "room4"),
        done(3, 1, "release_object", 10),
        (3, "done", {}),
    ]
    pairs = {1: ("room1", "room2"), 2: ("room3", "room2"), 3: ("room2", "room4")}
    module_steps = sum(e[2]["steps"] for e in events if e[1] == "module_done")
    legs = leg_gap().legs_of_run(events, pairs, module_steps + 25)
    got = [(g["kind"], g.get("a"), g.get("b"), g["steps"]) for g in legs]
    assert got == [
        ("empty", "room1", "room3", 140),  # from where task 1's attempt left the robot
        ("loaded", "room3", "room2", 360),
        ("waste", None, None, 210),
        ("empty", "room2", "room1", 230),
        ("loaded", "room1", "room2", 335),
        ("chained", "room2", "room4", 265),
        ("waste", None, None, 25),  # steps outside every module
    ]
    assert sum(g["steps"] for g in legs) == module_steps + 25
