"""Eq (5) as a pure decision, with hand-computed slack.

Priors (steps): navigate 60, go_to_room 180, find_object 90, release_object 15; one step
is 0.064 s.  A delivery room3→room4 started in room3 skips its first navigate and
go_to_room: find 90 + navigate 60 + go_to_room 180 + release 15 = 345 steps.  A delivery
room2→room1 from scratch, started outside room2: 60 + 180 + 90 + 60 + 180 + 15 = 585.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

import pytest

from app.scheduler.adjustment import (
    Candidate,
    HeldTask,
    SwitchDecision,
    SwitchReason,
    decide_next,
    decide_switch,
)
from app.scheduler.estimates import TravelCosts
from app.scheduler.library import expand, parse_definition
from app.scheduler.model import Plan, TravelStat
from tests.unit.scheduler.support import default_library

NOW = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
ROOMS = {"room1", "room2", "room3", "room4", "corridor"}
DELIVER = parse_definition(default_library()["deliver"], ROOMS)
# The detour of room3→room4 from room3 (345) + room2→room1 from room4 (585) = 930 steps.
DETOUR_AND_REST_S = 930 * 0.064  # 59.52 s


def plan(src: str, dst: str) -> Plan:
    return expand("deliver", 1, DELIVER, from_room=src, to_room=dst)


def held(
    deadline_s: float,
    *,
    src: str = "room2",
    dst: str = "room1",
    checkpoint: int = -1,
    module_index: int = 1,
    current: bool = True,
    critical: bool = False,
    task: int = 1,
) -> HeldTask:
    return HeldTask(
        task,
        NOW + timedelta(seconds=deadline_s),
        plan(src, dst),
        checkpoint,
        module_index,
        current=current,
        critical=critical,
    )


def decide(deadline_s: float, *, checkpoint: int = -1, module_index: int = 1, **kw: Any) -> Any:
    active = held(deadline_s, checkpoint=checkpoint, module_index=module_index)
    found = Candidate(2, plan("room3", "room4"), -1, priority=0.5)
    args: dict[str, Any] = {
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
    return decide_switch(**args)


# ---------------------------------------------------------------- passing a room (rule 2)


def test_switch_when_slack_after_the_detour_exceeds_threshold() -> None:
    # slack = 120 − 59.52 = 60.48 s > 60 s
    d = decide(120)
    assert d.switch and d.reason is SwitchReason.SWITCH and (d.from_task, d.to_task) == (1, 2)
    assert d.slack_s == pytest.approx(120 - DETOUR_AND_REST_S) == pytest.approx(60.48)
    assert "resumes from its checkpoint" in d.message


def test_no_switch_at_or_below_threshold_counting_the_detour() -> None:
    d = decide(119.52)  # slack exactly 60 s after the detour
    assert not d.switch and d.reason is SwitchReason.LOW_SLACK
    assert d.slack_s == pytest.approx(60.0)
    assert d.declined == ((2, SwitchReason.LOW_SLACK),)
    # Without the detour the slack would have been 119.52 − 585·0.064 = 82.1 s: enough.


def test_learned_costs_change_the_decision() -> None:
    # corridor → room2 learned at 1000 steps (one sample): (180 + 1000)/2 = 590 steps
    slow = TravelCosts({("corridor", "room2"): TravelStat(1000.0, 1)})
    d = decide(120, costs=slow)
    # 345 + (60 + 590 + 90 + 60 + 180 + 15 = 995) = 1340 steps = 85.76 s; slack 34.24 s
    assert d.reason is SwitchReason.LOW_SLACK and d.slack_s == pytest.approx(34.24)


def test_never_leave_a_task_whose_next_subtask_is_here() -> None:
    # heading to room2 for task 1's pick-up; task 2 also starts in room2 and has all the
    # slack in the world: task 1's object is picked up first.
    other = Candidate(2, plan("room2", "room3"), -1, priority=5.0)
    d = decide(100_000, robot_room="room2", candidates=[other])
    assert not d.switch and d.reason is SwitchReason.WORK_HERE and d.from_task == 1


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


def test_critical_active_task_is_not_delayed_but_a_critical_candidate_goes_first() -> None:
    urgent = held(100_000, critical=True)
    d = decide(100_000, held=[urgent])
    assert not d.switch and d.reason is SwitchReason.CRITICAL
    boss = Candidate(2, plan("room3", "room4"), -1, priority=10.5, critical=True)
    d = decide(70, candidates=[boss])  # slack 10.48 s: a normal task would wait
    assert d.switch and d.to_task == 2


def test_nothing_here_or_adjustment_off() -> None:
    assert decide(1000, robot_room="room4").reason is SwitchReason.NO_CANDIDATE
    assert decide(1000, enabled=False).reason is SwitchReason.DISABLED
    assert decide(1000, robot_room=None).reason is SwitchReason.NO_POSITION
    assert decide(1000, held=[]).reason is SwitchReason.NO_ACTIVE_TASK


# ---------------------------------------------------------------- at a boundary (rule 3)


def boundary(next_up: HeldTask | None, *, suspended: tuple[HeldTask, ...] = (), **kw: Any) -> Any:
    """The robot has just released an object in room3 and holds no current task."""
    args: dict[str, Any] = {
        "robot_room": "room3",
        "held": list(suspended),
        "next_up": next_up,
        "candidates": [Candidate(2, plan("room3", "room4"), -1, priority=0.4)],
        "now": NOW,
        "costs": TravelCosts(),
        "step_s": 0.064,
        "threshold_s": 60.0,
        "capacity": 1,
    }
    args.update(kw)
    d: SwitchDecision = decide_next(**args)
    return d


def test_task_starting_where_the_robot_finished_goes_before_next_up() -> None:
    # next up: room2→room1 (top by Eq 3–4); room3→room4 starts here.
    # slack of next up after the detour: 200 − 59.52 = 140.48 s > 60 s
    d = boundary(held(200, current=False, module_index=0))
    assert d.switch and d.reason is SwitchReason.NATURAL_NEXT
    assert (d.from_task, d.to_task) == (1, 2)
    assert d.slack_s == pytest.approx(140.48)


def test_next_up_keeps_its_turn_when_the_detour_would_eat_its_slack() -> None:
    d = boundary(held(119.52, current=False, module_index=0))  # exactly 60 s left
    assert not d.switch and d.reason is SwitchReason.LOW_SLACK
    assert d.declined == ((2, SwitchReason.LOW_SLACK),)


def test_next_up_that_starts_here_needs_no_switch() -> None:
    d = boundary(held(50, src="room3", dst="room1", current=False, module_index=0))
    assert not d.switch and d.reason is SwitchReason.WORK_HERE


def test_suspended_task_is_resumed_unless_its_slack_allows_the_detour() -> None:
    left = held(200, current=False, module_index=0)  # suspended earlier, next up again
    assert boundary(left, suspended=(left,)).reason is SwitchReason.NATURAL_NEXT
    tight = held(100, current=False, module_index=0)  # 100 − 59.52 = 40.48 s
    d = boundary(tight, suspended=(tight,))
    assert not d.switch and d.reason is SwitchReason.LOW_SLACK
    assert d.slack_s == pytest.approx(40.48)


def test_every_suspended_task_limits_the_detour() -> None:
    # next up is relaxed, but a suspended room4→room1 task is tight:
    # its rest from room4 skips to find 90 + navigate 60 + go_to_room 180 + release 15
    # = 345 steps; 345 + 345 = 690 steps = 44.16 s; slack 100 − 44.16 = 55.84 s ≤ 60 s
    waiting = held(100, src="room4", dst="room1", current=False, module_index=0, task=5)
    d = boundary(held(10_000, current=False, module_index=0), suspended=(waiting,))
    assert d.reason is SwitchReason.LOW_SLACK and d.slack_s == pytest.approx(55.84)


def test_boundary_respects_gripper_critical_and_the_switch_off() -> None:
    # a suspended task with its object still in the gripper (capacity 1)
    carrying = held(10_000, checkpoint=0, current=False, module_index=0, task=5)
    assert boundary(held(10_000, current=False), suspended=(carrying,)).reason is (
        SwitchReason.GRIPPER_FULL
    )
    assert boundary(held(10_000, current=False, critical=True)).reason is SwitchReason.CRITICAL
    assert boundary(held(10_000, current=False), enabled=False).reason is SwitchReason.DISABLED
    assert boundary(None).reason is SwitchReason.NO_ACTIVE_TASK
    assert boundary(held(10_000, current=False), robot_room="room4").reason is (
        SwitchReason.NO_CANDIDATE
    )
