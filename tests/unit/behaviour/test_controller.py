"""How the specific module and the common modules share the wheels, and the registry."""

from __future__ import annotations

from typing import Any

import pytest

from app.behaviour.controller import ModuleController
from app.behaviour.go_to_room import GoToRoomConfig, GoToRoomModule
from app.behaviour.module import ModuleStatus
from app.behaviour.navigate import NavigateModule
from app.behaviour.registry import (
    MODULE_NAMES,
    UnknownModuleError,
    create_controller,
    create_module,
)
from app.core.modules import CATALOGUE
from app.core.percept import GripperAction, MotorCommand
from tests.unit.behaviour.percepts import door, percept


def test_navigate_searches_while_the_target_door_is_out_of_sight() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    step = controller.step(percept())
    # navigate looks around first (a full scan), then cruises.
    assert (step.module, step.behaviour) == ("navigate", "scan_corridor")
    assert step.command == MotorCommand(-0.95, 0.95)
    # go_to_room's own network still ran and chose its blind search.
    assert step.steps["go_to_room"].behaviour == "scan_for_target_door"
    assert step.status is ModuleStatus.RUNNING


def test_the_specific_module_acts_once_its_door_is_in_view() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    step = controller.step(percept(doors=(door("red", -0.4, 0.2),)))
    assert (step.module, step.behaviour) == ("go_to_room", "steer_to_target_door")
    assert step.command.left > step.command.right
    assert step.trace is step.steps["go_to_room"].trace


def test_avoid_obstacles_takes_over_when_an_ir_reading_passes_its_threshold() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    step = controller.step(
        percept(ir=(800, 600, 100, 0, 0, 0, 0, 0), doors=(door("red", 0.3, 0.2),))
    )
    assert (step.module, step.behaviour) == ("avoid_obstacles", "veer_right")
    assert step.command.right < step.command.left
    assert "obstacle_left" in step.reason


def test_find_object_grips_a_parcel_met_at_an_angle_instead_of_turning_away() -> None:
    # The parcel touches the front-right beam (IR 950, past even the gripping threshold)
    # and the gripper senses it in reach: grip it, do not turn away from it.
    controller = create_controller("find_object")
    touching = percept(
        ir=(0, 0, 0, 950, 0, 0, 0, 0), light=(30, 110, 350, 800, 450, 100, 20, 20), room="room3"
    )
    in_reach = controller.step(
        percept(ir=touching.ir, light=touching.light, object_in_reach=True, room="room3")
    )
    assert (in_reach.module, in_reach.behaviour) == ("find_object", "grip_object")
    assert in_reach.command.gripper is GripperAction.GRIP
    # Not yet in reach, the same reading is an obstacle: avoid_obstacles still acts.
    controller.reset()
    assert controller.step(touching).module == "avoid_obstacles"


def test_waiting_at_a_closed_exit_is_blocked_not_stuck() -> None:
    specific = GoToRoomModule("room4", "yellow", config=GoToRoomConfig(stuck_after=10))
    controller = ModuleController(specific, fallback=(NavigateModule(),))
    closed = percept(doors=(door("black", 0.0, 0.5),), room="room2")
    steps = [controller.step(closed) for _ in range(30)]
    assert {(s.module, s.behaviour) for s in steps} == {("navigate", "wait_at_closed_exit")}
    assert {s.status for s in steps} == {ModuleStatus.BLOCKED}
    assert all(s.command == MotorCommand(0.0, 0.0) for s in steps)
    assert specific.steps_without_progress == 0


def test_a_scripted_approach_gives_the_module_and_behaviour_sequences() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    script = [
        percept(),
        percept(doors=(door("red", 0.5, 0.2),)),
        percept(doors=(door("red", 0.05, 0.3),)),
        percept(doors=(door("red", 0.0, 0.8),)),
        percept(),
        percept(room="room1"),
    ]
    steps = [controller.step(p) for p in script]
    assert [(s.module, s.behaviour) for s in steps] == [
        ("navigate", "scan_corridor"),
        ("go_to_room", "steer_to_target_door"),
        ("go_to_room", "approach_target_door"),
        ("go_to_room", "pass_through_door"),
        ("go_to_room", "pass_through_door"),
        ("go_to_room", None),
    ]
    assert steps[-1].status is ModuleStatus.SUCCEEDED
    assert steps[-1].command == MotorCommand(0.0, 0.0)


def test_reset_restarts_every_module() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    controller.step(percept(doors=(door("red", 0.05, 0.4),)))
    controller.reset()
    step = controller.step(percept(doors=(door("black", 0.05, 0.4),)))
    assert step.module == "navigate"  # the red sighting is forgotten: no wait


def test_the_registry_has_exactly_the_planners_names() -> None:
    assert set(MODULE_NAMES) == {
        "navigate",
        "go_to_room",
        "find_object",
        "release_object",
        "avoid_obstacles",
        "recover",
        "park",
    }
    assert set(MODULE_NAMES) == set(CATALOGUE)  # one factory per catalogue module
    for name in MODULE_NAMES:
        params: dict[str, Any] = {"room": "room2"} if name == "go_to_room" else {}
        assert create_module(name, **params).name == name
        assert create_controller(name, **params).specific.name == name


def test_go_to_room_takes_the_default_colour_of_its_room() -> None:
    module = create_module("go_to_room", room="room3")
    assert isinstance(module, GoToRoomModule)
    assert module.colour == "blue"
    assert module.other_colours == {"red", "green", "yellow"}


def test_go_to_room_takes_its_colour_and_the_others_from_the_office() -> None:
    doors = {"room1": "magenta", "room2": "cyan", "room3": "red", "lab": "green"}
    controller = create_controller("go_to_room", room="lab", door_colours=doors)
    module = controller.specific
    assert isinstance(module, GoToRoomModule)
    assert (module.room, module.colour) == ("lab", "green")
    assert module.other_colours == {"magenta", "cyan", "red"}
    step = controller.step(percept(doors=(door("green", -0.4, 0.2),)))
    assert (step.module, step.behaviour) == ("go_to_room", "steer_to_target_door")
    with pytest.raises(ValueError, match="known rooms: room1, room2, room3, lab"):
        create_controller("go_to_room", room="room4", door_colours=doors)
    # modules that do not look for doors ignore what the office's doors look like
    assert create_controller("find_object", door_colours=doors).specific.name == "find_object"


def test_the_registry_rejects_unknown_names_and_parameters() -> None:
    with pytest.raises(UnknownModuleError, match="unknown module 'fly'; known modules: navigate"):
        create_module("fly")
    with pytest.raises(TypeError, match="module 'find_object'"):
        create_module("find_object", room="room1")
    with pytest.raises(ValueError, match="no door colour known for 'lab'; known rooms: room1"):
        create_module("go_to_room", room="lab")


def test_a_percept_with_missing_sensors_is_refused() -> None:
    controller = create_controller("navigate")
    with pytest.raises(ValueError, match="needs 8 IR and 8 light readings"):
        controller.step(percept(ir=(0.0,) * 5))
