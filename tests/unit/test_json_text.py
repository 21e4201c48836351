"""The SQLite engines' JSON text: a snapshot's trail written from kept point texts reads
back exactly as ``json.dumps`` would have it."""

from __future__ import annotations

import json
import math

from app.core.percept import MotorCommand
from app.db import json_text
from app.robot import Simulator, load_world


def _snapshots(steps: int, every: int) -> list[dict[str, object]]:
    sim = Simulator(load_world(), seed=3, start="corridor")
    snaps = []
    for i in range(steps):
        sim.step(MotorCommand(0.7, 0.4 if i % 200 < 100 else 0.8))
        if i % every == every - 1:
            snaps.append(sim.snapshot())
    return snaps


def test_snapshots_read_back_as_json_dumps_writes_them() -> None:
    snaps = _snapshots(900, 90)
    assert len(snaps) == 10
    for snap in snaps:  # later snapshots reuse most of the earlier ones' points
        text = json_text.dumps(snap)
        assert json.loads(text) == json.loads(json.dumps(snap))
        assert len(json.loads(text)["trail"]) == min(500, snap["step"] + 1)  # type: ignore[operator]


def test_zero_signs_and_odd_floats_are_kept() -> None:
    for trail in (
        [[1.5, 2.5], [-0.0, 3.0], [0.0, 3.0]],
        [[1.5, math.nan], [1.5, 2.5]],
        [[1.5, math.inf], [2.0, -math.inf]],
        [[1.5, 2], [1.5, 2.5]],  # an int
        [[1.5, 2.5, 3.5]],
    ):
        text = json_text.dumps({"format": 2, "trail": trail})
        back = json.loads(text)["trail"]
        assert json.dumps(back) == json.dumps(trail)
        assert [math.copysign(1, p[0]) for p in back] == [math.copysign(1, p[0]) for p in trail]


def test_other_values_are_json_dumps_text() -> None:
    for value in ({"a": [1, 2.5], "b": None}, [1, 2], {"trail": "none"}, {"trail": []}, 3.5):
        assert json_text.dumps(value) == json.dumps(value)
    assert json.loads(json_text.dumps({"trail": [[1.25, 2.5]]})) == {"trail": [[1.25, 2.5]]}
