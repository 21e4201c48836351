"""Scripted percepts through each module: what the wheels and gripper do, and the status.

Wheel commands are (left, right) fractions of top speed; a right turn has the right
wheel slower than the left.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from app.behaviour.avoid_obstacles import AvoidObstaclesConfig, AvoidObstaclesModule
from app.behaviour.definition import BehaviourRole
from app.behaviour.find_object import (
    FindObjectConfig,
    FindObjectModule,
    ReleaseObjectConfig,
    ReleaseObjectModule,
)
from app.behaviour.go_to_room import GoToRoomConfig, GoToRoomModule
from app.behaviour.module import ModuleStatus
from app.behaviour.navigate import NavigateConfig, NavigateModule
from app.core.percept import GripperAction, MotorCommand, Percept
from tests.unit.behaviour.percepts import door, percept

STOP = MotorCommand(0.0, 0.0)


def _wheels(command: MotorCommand) -> tuple[float, float]:
    return command.left, command.right


# --- avoid obstacles -------------------------------------------------------------------


def test_obstacle_close_on_the_left_turns_the_robot_right() -> None:
    module = AvoidObstaclesModule()
    step = module.step(percept(ir=(800, 600, 100, 0, 0, 0, 0, 0)))
    assert step.behaviour == "veer_right"
    # closeness (800-400)/623 = 0.642: turn 0.2 + 0.5·0.642 = 0.521, forward 0.3·0.358 = 0.107
    assert _wheels(step.command) == pytest.approx((0.628, -0.414), abs=1e-3)
    assert step.command.right < step.command.left


def test_obstacle_close_on_the_right_turns_the_robot_left() -> None:
    step = AvoidObstaclesModule().step(percept(ir=(0, 0, 0, 100, 600, 800, 0, 0)))
    assert step.behaviour == "veer_left"
    assert step.command.left < step.command.right


def test_obstacle_dead_ahead_turns_on_the_spot_away_from_the_nearer_side() -> None:
    step = AvoidObstaclesModule().step(percept(ir=(0, 200, 700, 500, 0, 0, 0, 0)))
    assert step.behaviour == "turn_away"
    assert _wheels(step.command) == (0.5, -0.5)  # left side nearer: spin right


def test_avoid_obstacles_can_yield_while_an_object_is_in_the_grippers_reach() -> None:
    ahead = (0.0, 0.0, 900.0, 900.0, 0.0, 0.0, 0.0, 0.0)
    yielding = AvoidObstaclesModule(config=AvoidObstaclesConfig(yield_to_gripper=True))
    assert yielding.step(percept(ir=ahead, object_in_reach=True)).status is ModuleStatus.SUCCEEDED
    # Holding something, or without the option, the reading is an obstacle again.
    assert yielding.step(percept(ir=ahead, object_in_reach=True, holding=True)).behaviour == (
        "turn_away"
    )
    plain = AvoidObstaclesModule()
    assert plain.step(percept(ir=ahead, object_in_reach=True)).behaviour == "turn_away"


def test_avoid_obstacles_succeeds_when_clear_and_is_stuck_against_a_wall() -> None:
    assert AvoidObstaclesModule().step(percept()).status is ModuleStatus.SUCCEEDED
    module = AvoidObstaclesModule(config=AvoidObstaclesConfig(stuck_after=3))
    wall = percept(ir=(0, 0, 900, 900, 0, 0, 0, 0))
    statuses = [module.step(wall).status for _ in range(4)]
    assert statuses == [ModuleStatus.RUNNING] * 3 + [ModuleStatus.STUCK]


# --- go to a room ----------------------------------------------------------------------


def test_target_door_seen_to_the_right_steers_right() -> None:
    module = GoToRoomModule("room1", "red")
    step = module.step(percept(doors=(door("green", 0.3, 0.3), door("red", -0.4, 0.2))))
    assert step.behaviour == "steer_to_target_door"
    # forward 0.1, turn 1.0·(-0.4): left 0.5, right -0.3
    assert _wheels(step.command) == pytest.approx((0.5, -0.3))


def test_centred_target_door_is_approached_slower_as_it_grows() -> None:
    module = GoToRoomModule("room1", "red")
    far = module.step(percept(doors=(door("red", 0.0, 0.14),)))
    near = module.step(percept(doors=(door("red", 0.0, 0.56),)))
    assert far.behaviour == near.behaviour == "approach_target_door"
    # 0.3 + 0.6·(1 - w/0.7): 0.78 at w=0.14, 0.42 at w=0.56
    assert _wheels(far.command) == pytest.approx((0.78, 0.78))
    assert _wheels(near.command) == pytest.approx((0.42, 0.42))


def test_target_door_turning_black_makes_the_robot_wait_with_wheels_stopped() -> None:
    module = GoToRoomModule("room1", "red")
    assert module.step(percept(doors=(door("red", 0.05, 0.4),))).behaviour == "approach_target_door"
    step = module.step(percept(doors=(door("black", 0.08, 0.4),)))
    assert step.behaviour == "wait_at_closed_door"
    assert step.role is BehaviourRole.WAIT
    assert step.command == STOP
    assert step.status is ModuleStatus.BLOCKED
    # The door stays shut: still waiting long after the memory of red would have expired.
    for _ in range(200):
        step = module.step(percept(doors=(door("black", 0.08, 0.4),)))
    assert step.behaviour == "wait_at_closed_door"
    assert step.status is ModuleStatus.BLOCKED
    # It opens: the robot goes on at once.
    assert module.step(percept(doors=(door("red", 0.08, 0.4),))).behaviour == "approach_target_door"


def _granted(p: Percept, granted: bool | None) -> Percept:
    return replace(p, door_granted=granted)


def test_go_to_room_asks_for_its_doorway_and_waits_while_another_robot_holds_it() -> None:
    module = GoToRoomModule("room1", "red")
    near = percept(doors=(door("red", 0.0, 0.5),))
    # A solo robot (no reservations): no request, the plain network.
    solo = module.step(near)
    assert (solo.behaviour, solo.command.door_request) == ("approach_target_door", None)
    assert "wait_for_door" not in module.network.definition.behaviour_names
    module = GoToRoomModule("room1", "red")
    first = module.step(_granted(near, True))
    assert (first.behaviour, first.command.door_request) == ("approach_target_door", "room1")
    # Another robot holds the doorway: the robot backs off from the near door, blocked.
    held = module.step(_granted(near, False))
    assert (held.behaviour, held.status, held.command.door_request) == (
        "wait_for_door",
        ModuleStatus.BLOCKED,
        "room1",
    )
    assert held.command.left == held.command.right < 0.0
    far = module.step(_granted(percept(doors=(door("red", 0.0, 0.3),)), False))
    assert (far.behaviour, far.command) == (
        "wait_for_door",
        MotorCommand(0.0, 0.0, door_request="room1"),
    )
    # Granted: on it goes.
    assert module.step(_granted(near, True)).behaviour == "approach_target_door"
    # In the room: it lets go of the doorway.
    inside = module.step(_granted(percept(room="room1"), True))
    assert (inside.status, inside.command.door_request) == (ModuleStatus.SUCCEEDED, None)


def test_navigate_waits_inside_for_its_exit_while_another_robot_comes_in() -> None:
    module = NavigateModule()
    exit_door = percept(room="room2", doors=(door("green", 0.0, 0.5),))
    first = module.step(_granted(exit_door, True))
    assert (first.behaviour, first.command.door_request) == ("exit_room", "room2")
    held = module.step(_granted(exit_door, False))
    assert (held.behaviour, held.status) == ("wait_for_exit", ModuleStatus.BLOCKED)
    assert module.step(_granted(exit_door, True)).behaviour == "exit_room"


def test_closed_door_recognised_by_elimination_is_approached_then_waited_at() -> None:
    module = GoToRoomModule("room1", "red", other_colours=("green", "blue", "yellow"))
    for colour in ("green", "blue", "yellow"):
        module.step(percept(doors=(door(colour, 0.9, 0.1),)))
    far = module.step(percept(doors=(door("black", -0.2, 0.2),)))
    assert far.behaviour == "approach_closed_door"
    assert far.command.left > far.command.right  # black door to the right: steer right
    near = module.step(percept(doors=(door("black", 0.0, 0.5),)))
    assert near.behaviour == "wait_at_closed_door"
    assert near.command == STOP


def test_a_black_door_is_not_the_target_without_evidence() -> None:
    step = GoToRoomModule("room1", "red").step(percept(doors=(door("black", 0.0, 0.5),)))
    assert step.behaviour == "scan_for_target_door"
    assert step.role is BehaviourRole.EXPLORE


def test_robot_keeps_passing_after_the_door_leaves_the_image() -> None:
    module = GoToRoomModule("room1", "red", config=GoToRoomConfig(pass_steps=3))
    assert module.step(percept(doors=(door("red", 0.0, 0.8),))).behaviour == "pass_through_door"
    # Inside the frame the door is out of sight; the right post is closer (IR 300 vs 100).
    inside = percept(ir=(100, 0, 0, 0, 0, 300, 0, 0))
    steps = [module.step(inside) for _ in range(3)] + [module.step(percept())]
    assert [s.behaviour for s in steps] == ["pass_through_door"] * 3 + ["scan_for_target_door"]
    # 0.7 forward, turn 0.0005·(300-100) = 0.1 to the left, away from the right post.
    assert _wheels(steps[0].command) == pytest.approx((0.6, 0.8))


def test_go_to_room_reports_goal_reached_and_stuck() -> None:
    done = GoToRoomModule("room1", "red").step(percept(room="room1"))
    assert done.status is ModuleStatus.SUCCEEDED
    assert done.command == STOP
    assert done.behaviour is None
    module = GoToRoomModule("room1", "red", config=GoToRoomConfig(stuck_after=5))
    statuses = [module.step(percept()).status for _ in range(6)]
    assert statuses == [ModuleStatus.RUNNING] * 5 + [ModuleStatus.STUCK]
    # Progress (the target comes into view) clears it.
    assert module.step(percept(doors=(door("red", 0.5, 0.1),))).status is ModuleStatus.RUNNING


def test_reset_forgets_the_last_target_sighting() -> None:
    module = GoToRoomModule("room1", "red")
    module.step(percept(doors=(door("red", 0.05, 0.4),)))
    module.reset()
    step = module.step(percept(doors=(door("black", 0.05, 0.4),)))
    assert step.behaviour == "scan_for_target_door"
    assert module.steps_without_progress == 0


# --- find objects and release ----------------------------------------------------------


def test_light_strongest_on_the_left_turns_the_robot_left() -> None:
    step = FindObjectModule().step(percept(light=(300, 200, 50, 20, 10, 10, 10, 40)))
    assert step.behaviour == "face_light"
    assert _wheels(step.command) == pytest.approx((-0.4, 0.4))


def test_light_ahead_is_approached() -> None:
    step = FindObjectModule().step(percept(light=(10, 50, 400, 380, 50, 10, 0, 0)))
    assert step.behaviour == "approach_light"
    # speed 0.3 + 0.6·(1 - 400/1023) = 0.665; turn 0.5·20/780 = 0.0128 to the left
    assert _wheels(step.command) == pytest.approx((0.652, 0.678), abs=1e-3)


def test_no_light_searches_by_turning_then_by_wandering() -> None:
    module = FindObjectModule(config=FindObjectConfig(search_turn_steps=2, search_wander_steps=1))
    behaviours = [module.step(percept()).behaviour for _ in range(4)]
    assert behaviours == [
        "search_by_turning",
        "search_by_turning",
        "search_by_wandering",
        "search_by_turning",
    ]


def test_object_in_reach_is_gripped() -> None:
    step = FindObjectModule().step(
        percept(light=(0, 0, 900, 900, 0, 0, 0, 0), object_in_reach=True)
    )
    assert step.behaviour == "grip_object"
    assert step.command == MotorCommand(0.0, 0.0, GripperAction.GRIP)


def test_find_object_reports_goal_reached_and_stuck() -> None:
    assert FindObjectModule().step(percept(holding=True)).status is ModuleStatus.SUCCEEDED
    module = FindObjectModule(config=FindObjectConfig(stuck_after=5))
    statuses = [module.step(percept(room="room1")).status for _ in range(6)]
    assert statuses == [ModuleStatus.RUNNING] * 5 + [ModuleStatus.STUCK]
    brighter = percept(light=(100, 0, 0, 0, 0, 0, 0, 0), room="room1")
    assert module.step(brighter).status is ModuleStatus.RUNNING


def test_facing_a_light_behind_keeps_one_way_round() -> None:
    # The light is behind and the two back readings swap places from step to step
    # (noise, or the parcel shading one of them): the robot must keep turning one way.
    module = FindObjectModule()
    behind_right = percept(light=(40, 20, 20, 20, 20, 40, 180, 160), room="room2")
    behind_left = percept(light=(40, 20, 20, 20, 20, 40, 160, 180), room="room2")
    steps = [module.step(p) for p in (behind_right, behind_left) * 4]
    assert {s.behaviour for s in steps} == {"face_light"}
    assert {_wheels(s.command) for s in steps} == {(0.4, -0.4)}  # right, as first seen
    # Once the light is on a side sensor the robot turns toward it.
    side_left = percept(light=(300, 100, 20, 20, 20, 40, 60, 100), room="room2")
    assert _wheels(module.step(side_left).command) == (-0.4, 0.4)


def test_release_drives_on_to_the_lamp_then_lets_go() -> None:
    module = ReleaseObjectModule(config=ReleaseObjectConfig(settle_steps=2, drop_light=800))
    dim = percept(holding=True, light=(300, 0, 0, 300, 0, 0, 0, 0), room="room1")
    lamp = percept(holding=True, light=(850, 0, 0, 850, 0, 0, 0, 0), room="room1")
    # Clear of the door first (2 steps, even under the lamp), then on while the light is
    # dim, and down once the light says the robot is at the lamp.
    steps = [module.step(p) for p in (lamp, lamp, dim, dim, lamp)]
    assert [s.behaviour for s in steps] == ["move_clear_of_door"] * 4 + ["put_down_object"]
    assert _wheels(steps[0].command) == pytest.approx((0.8, 0.8))  # balanced light: straight on
    assert steps[4].command == MotorCommand(0.0, 0.0, GripperAction.RELEASE)
    assert module.step(percept(room="room1")).status is ModuleStatus.SUCCEEDED


def test_release_bends_toward_the_lamp() -> None:
    module = ReleaseObjectModule()
    step = module.step(percept(holding=True, light=(400, 0, 0, 0, 0, 0, 0, 0), room="room1"))
    left, right = _wheels(step.command)
    assert step.behaviour == "move_clear_of_door"
    assert right > left  # the lamp is on the left: turn left


def test_release_gives_up_looking_for_the_lamp_after_max_settle_steps() -> None:
    module = ReleaseObjectModule(config=ReleaseObjectConfig(settle_steps=1, max_settle_steps=4))
    dark = percept(holding=True, room="room1")
    behaviours = [module.step(dark).behaviour for _ in range(5)]
    assert behaviours == ["move_clear_of_door"] * 4 + ["put_down_object"]


def test_release_stops_where_something_is_in_reach() -> None:
    module = ReleaseObjectModule(config=ReleaseObjectConfig(settle_steps=1))
    dark = percept(holding=True, room="room1")
    blocked = percept(holding=True, object_in_reach=True, room="room1")
    assert [module.step(p).behaviour for p in (dark, dark, blocked)] == [
        "move_clear_of_door",
        "move_clear_of_door",
        "put_down_object",
    ]


def test_release_is_stuck_when_the_object_will_not_let_go() -> None:
    config = ReleaseObjectConfig(settle_steps=0, max_settle_steps=0, stuck_after=3)
    module = ReleaseObjectModule(config=config)
    statuses = [module.step(percept(holding=True)).status for _ in range(3)]
    assert statuses == [ModuleStatus.RUNNING, ModuleStatus.RUNNING, ModuleStatus.STUCK]


def test_release_pushed_out_of_its_room_drives_back_in_before_it_lets_go() -> None:
    config = ReleaseObjectConfig(settle_steps=1, max_settle_steps=2)
    module = ReleaseObjectModule(config=config)
    inside = _granted(percept(holding=True, room="room3"), True)
    outside = _granted(percept(holding=True, doors=(door("blue", 0.0, 0.5),)), True)
    assert module.step(inside).behaviour == "move_clear_of_door"
    # Out in the corridor with the parcel (another robot turned it away): it heads back
    # for room3's blue door and asks for that doorway, it does not put anything down.
    back = [module.step(outside) for _ in range(5)]
    assert {s.behaviour for s in back} == {"approach_target_door"}
    assert {s.command.door_request for s in back} == {"room3"}
    assert all(s.command.gripper is GripperAction.NONE for s in back)
    assert all(s.status is ModuleStatus.RUNNING for s in back)
    assert module.returning
    # Held at the doorway by another robot: it waits (blocked, not stuck).
    held = module.step(_granted(percept(holding=True, doors=(door("blue", 0.0, 0.3),)), False))
    assert (held.behaviour, held.status) == ("wait_for_door", ModuleStatus.BLOCKED)
    # Back in room3: it settles afresh, then lets go there.
    again = [module.step(inside).behaviour for _ in range(3)]
    assert not module.returning
    assert again == ["move_clear_of_door"] * 2 + ["put_down_object"]


def test_a_solo_release_lets_go_wherever_it_settles() -> None:
    # Without door reservations (a solo robot) the module is the plain one.
    module = ReleaseObjectModule(config=ReleaseObjectConfig(settle_steps=1, max_settle_steps=2))
    steps = [module.step(percept(holding=True, room=r)) for r in ("room3", "corridor", "corridor")]
    assert [s.behaviour for s in steps] == ["move_clear_of_door"] * 2 + ["put_down_object"]
    assert not module.returning


# --- navigate --------------------------------------------------------------------------


def test_navigate_heads_for_the_exit_of_a_room() -> None:
    step = NavigateModule().step(percept(doors=(door("green", 0.1, 0.3),), room="room2"))
    assert step.behaviour == "exit_room"
    # speed 0.2 + 0.7·(1 - 0.3/0.7) = 0.6, turn 0.1 to the left
    assert _wheels(step.command) == pytest.approx((0.5, 0.7), abs=1e-4)


def test_navigate_waits_in_front_of_a_closed_exit() -> None:
    step = NavigateModule().step(percept(doors=(door("black", 0.0, 0.5),), room="room2"))
    assert step.behaviour == "wait_at_closed_exit"
    assert step.command == STOP
    assert step.status is ModuleStatus.BLOCKED


def test_navigate_scans_then_cruises_the_corridor() -> None:
    module = NavigateModule(config=NavigateConfig(cruise_steps=2, scan_steps=1))
    steps = [module.step(percept(room=None)) for _ in range(4)]
    assert [s.behaviour for s in steps] == [
        "scan_corridor",
        "cruise_corridor",
        "cruise_corridor",
        "scan_corridor",
    ]
    assert _wheels(steps[0].command) == pytest.approx((-0.95, 0.95))
    assert _wheels(steps[1].command) == pytest.approx((0.9, 0.9))


def test_navigate_leaves_a_room_it_does_not_know_after_one_look_around() -> None:
    module = NavigateModule(config=NavigateConfig(lost_look_steps=2))
    exit_seen = percept(doors=(door("green", 0.0, 0.3),), room=None)
    steps = [module.step(exit_seen) for _ in range(3)]
    assert [s.behaviour for s in steps] == ["scan_corridor", "scan_corridor", "exit_room"]


def test_navigate_looks_around_when_the_tracker_puts_it_back_in_the_room_it_just_left() -> None:
    # Out of room3 the tracker says corridor, then (a false passage) room3 again: the robot
    # finishes clearing the door frame, then turns on the spot instead of driving on.
    module = NavigateModule(config=NavigateConfig(clear_steps=2, lost_look_steps=3))
    near_exit = percept(doors=(door("blue", 0.0, 0.8),), room="room3")
    beliefs = ["room3", "corridor", "room3", "room3", "room3", "room3", "room3", "corridor"]
    steps = [module.step(near_exit)] + [module.step(percept(room=r)) for r in beliefs]
    assert [s.behaviour for s in steps] == ["exit_room"] * 5 + ["scan_corridor"] * 3 + [None]
    assert _wheels(steps[5].command) == pytest.approx((-0.95, 0.95))
    assert steps[-1].status is ModuleStatus.SUCCEEDED


def test_navigate_where_doorways_are_reserved_does_not_doubt_that_passage() -> None:
    # The same beliefs where the office reserves doorways (several robots): no look around;
    # with other robots about, the look measured worse (docs/BEHAVIOUR.md).
    module = NavigateModule(config=NavigateConfig(clear_steps=2, lost_look_steps=3))
    near_exit = _granted(percept(doors=(door("blue", 0.0, 0.8),), room="room3"), True)
    beliefs = ["room3", "corridor", "room3", "room3", "room3", "room3", "room3"]
    steps = [module.step(near_exit)]
    steps += [module.step(_granted(percept(room=r), True)) for r in beliefs]
    assert "scan_corridor" not in [s.behaviour for s in steps]


def test_navigate_starts_that_look_clear_of_the_door_frame() -> None:
    # Still beside the door frame when the clearing drive ends (its left IR reads the wall),
    # the robot drives on until the IR is quiet, for at most another clear_steps: a turn on
    # the spot there would swing into the frame.
    module = NavigateModule(config=NavigateConfig(clear_steps=2, lost_look_steps=3))
    near_exit = percept(doors=(door("blue", 0.0, 0.8),), room="room3")
    wall = (300.0, 0, 0, 0, 0, 0, 0, 0)
    beliefs = ["room3", "corridor", "room3", "room3", "room3", "room3"]
    walls = [wall] * 5 + [(0.0,) * 8]
    steps = [module.step(near_exit)] + [
        module.step(percept(room=r, ir=ir)) for r, ir in zip(beliefs, walls, strict=True)
    ]
    assert [s.behaviour for s in steps] == ["exit_room"] * 6 + ["scan_corridor"]
    # Beside a wall that stays, the look starts clear_steps later at the latest.
    module = NavigateModule(config=NavigateConfig(clear_steps=2, lost_look_steps=3))
    steps = [module.step(near_exit)] + [
        module.step(percept(room=r, ir=wall)) for r in ["room3", "corridor"] + ["room3"] * 6
    ]
    assert [s.behaviour for s in steps] == ["exit_room"] * 7 + ["scan_corridor"] * 2


def test_navigate_still_in_the_room_after_that_look_acts_as_in_the_room() -> None:
    module = NavigateModule(config=NavigateConfig(clear_steps=2, lost_look_steps=3))
    module.step(percept(doors=(door("blue", 0.0, 0.8),), room="room3"))
    steps = [module.step(percept(room=r)) for r in ["room3", "corridor"] + ["room3"] * 8]
    assert [s.behaviour for s in steps][-6:] == ["scan_corridor"] * 3 + ["look_for_exit"] * 3


def test_navigate_does_not_cruise_into_a_doorway_from_the_corridor() -> None:
    module = NavigateModule(config=NavigateConfig(scan_steps=1))
    module.step(percept(room=None))
    doorway = percept(doors=(door("yellow", 0.0, 0.6),), room=None)
    assert module.step(doorway).behaviour == "scan_corridor"
    assert module.step(percept(room=None)).behaviour == "cruise_corridor"


def test_navigate_reports_goal_reached_and_stuck() -> None:
    assert NavigateModule().step(percept(room="corridor")).status is ModuleStatus.SUCCEEDED
    module = NavigateModule(config=NavigateConfig(stuck_after=5))
    steps = [module.step(percept(room="room3")) for _ in range(6)]
    assert steps[0].behaviour == "look_for_exit"  # it looks around first
    assert [s.status for s in steps] == [ModuleStatus.RUNNING] * 5 + [ModuleStatus.STUCK]
