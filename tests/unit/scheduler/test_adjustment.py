"""Eq (5) as a pure decision, with hand-computed slack."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from app.scheduler.adjustment import Candidate, HeldTask, SwitchReason, decide_switch
from app.scheduler.estimates import TravelCosts
from app.scheduler.library import expand, parse_definition
from app.scheduler.model import Plan, TravelStat
from tests.unit.scheduler.support import default_library

NOW = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
ROOMS = {"room1", "room2", "room3", "room4", "corridor"}
DELIVER = parse_definition(default_library()["deliver"], ROOMS)


def plan(src: str, dst: str) -> Plan:
    return expand("deliver", 1, DELIVER, from_room=src, to_room=dst)


def decide(deadline_s: float, *, checkpoint: int = -1, module_index: int = 1, **kw: object):  # type: ignore[no-untyped-def]
    active = HeldTask(
        1,
        NOW + timedelta(seconds=deadline_s),
        plan("room2", "room1"),
        checkpoint,
        module_index,
        current=True,
    )
    found = Candidate(2, plan("room3", "room4"), -1, priority=0.5)
    args = {
        "robot_room": "room3",
        "held": [active],
        "candidates": [found],
        "now": NOW,
        "costs": TravelCosts(),
        "step_s": 0.064,
        "threshold_s": 60.0,
        "capacity": 1,
    }
    args.update(kw)
    return decide_switch(**args)  # type: ignore[arg-type]


def test_switch_when_slack_exceeds_threshold() -> None:
    # remaining: go_to_room 180 + find 90 + navigate 60 + go_to_room 180 + release 15 = 525
    # steps × 0.064 s = 33.6 s; slack = 100 − 33.6 = 66.4 s > 60 s
    d = decide(100)
    assert d.switch and (d.from_task, d.to_task) == (1, 2)
    assert d.slack_s == pytest.approx(66.4)
    assert "resumes from its checkpoint" in d.message


def test_no_switch_at_or_below_threshold() -> None:
    d = decide(93.6)  # slack exactly 60 s
    assert not d.switch and d.reason is SwitchReason.LOW_SLACK
    assert d.declined == ((2, SwitchReason.LOW_SLACK),)


def test_learned_costs_change_the_decision() -> None:
    # room3 → room2 learned at 1000 steps (one sample): (180 + 1000)/2 = 590 steps
    slow = TravelCosts({("room3", "room2"): TravelStat(1000.0, 1)})
    d = decide(100, costs=slow)
    # remaining = 590 + 90 + 60 + 180 + 15 = 935 steps = 59.84 s; slack 40.16 s
    assert d.reason is SwitchReason.LOW_SLACK and d.slack_s == pytest.approx(40.16)


def test_full_gripper_blocks_a_pickup_but_not_other_work() -> None:
    # the active task carries its object (pick-up done)
    d = decide(1000, checkpoint=0, module_index=1)
    assert d.reason is SwitchReason.GRIPPER_FULL
    go = parse_definition(default_library()["go"], ROOMS)
    errand = Candidate(3, expand("go", 1, go, from_room=None, to_room="room3"), -1, 0.1)
    d = decide(1000, checkpoint=0, module_index=1, candidates=[errand])
    assert d.switch and d.to_task == 3
    d = decide(1000, checkpoint=0, capacity=2)
    assert d.switch and d.to_task == 2


def test_nothing_here_or_adjustment_off() -> None:
    assert decide(1000, robot_room="room4").reason is SwitchReason.NO_CANDIDATE
    assert decide(1000, enabled=False).reason is SwitchReason.DISABLED
    assert decide(1000, robot_room=None).reason is SwitchReason.NO_POSITION
    assert decide(1000, held=[]).reason is SwitchReason.NO_ACTIVE_TASK
