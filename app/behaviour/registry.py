"""The module names the planner uses, mapped to factories taking keyword parameters.

Names: :class:`~app.core.modules.ModuleName` (the catalogue).  What the robot knows of
its office before it moves — each room's door colour — comes as ``door_colours``
(room → colour, from the world file); without it the office's default colours hold
(:data:`~app.behaviour.go_to_room.DEFAULT_DOOR_COLOURS`).  Example::

    controller = create_controller(ModuleName.GO_TO_ROOM, room="room1", door_colours=doors)
    controller.reset()
    step = controller.step(percept)          # ControlStep: command, status, trace...
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from types import MappingProxyType
from typing import Any

from app.behaviour.avoid_obstacles import AvoidObstaclesConfig, AvoidObstaclesModule
from app.behaviour.config import EngineConfig
from app.behaviour.controller import ModuleController
from app.behaviour.find_object import (
    FindObjectConfig,
    FindObjectModule,
    ReleaseObjectConfig,
    ReleaseObjectModule,
)
from app.behaviour.go_to_room import DEFAULT_DOOR_COLOURS, GoToRoomConfig, GoToRoomModule
from app.behaviour.module import BehaviourModule
from app.behaviour.navigate import NavigateConfig, NavigateModule
from app.behaviour.park import ParkModule
from app.behaviour.recover import RecoverModule
from app.core.modules import ModuleName


def navigate(
    *, config: NavigateConfig | None = None, engine_config: EngineConfig | None = None
) -> NavigateModule:
    """*Navigate*: leave the current room for the corridor (goal ``in_corridor``)."""
    return NavigateModule(config=config, engine_config=engine_config)


def go_to_room(
    *,
    room: str,
    colour: str | None = None,
    other_colours: Collection[str] | None = None,
    door_colours: Mapping[str, str] | None = None,
    config: GoToRoomConfig | None = None,
    engine_config: EngineConfig | None = None,
) -> GoToRoomModule:
    """*Go to a room*: reach ``room`` through its door of ``colour`` (goal ``in_target_room``).

    ``door_colours`` is every room's door colour (room → colour; default: the office's
    default colours, room1 red, room2 green, room3 blue, room4 yellow).  ``colour``
    defaults to ``room``'s entry there, and ``ValueError`` names the known rooms when it
    has none; ``other_colours`` — the other doors' colours, used to recognise the
    target's door when it is closed — default to the other entries.
    """
    doors = DEFAULT_DOOR_COLOURS if door_colours is None else door_colours
    if colour is None:
        if room not in doors:
            raise ValueError(
                f"go_to_room: no door colour known for {room!r}; known rooms: "
                f"{', '.join(doors) or 'none'}"
            )
        colour = doors[room]
    if other_colours is None:
        other_colours = [c for c in doors.values() if c != colour]
    return GoToRoomModule(
        room, colour, other_colours=other_colours, config=config, engine_config=engine_config
    )


def find_object(
    *, config: FindObjectConfig | None = None, engine_config: EngineConfig | None = None
) -> FindObjectModule:
    """*Find objects*: follow the light to the object and grip it (goal ``holding_object``)."""
    return FindObjectModule(config=config, engine_config=engine_config)


def release_object(
    *,
    door_colours: Mapping[str, str] | None = None,
    config: ReleaseObjectConfig | None = None,
    engine_config: EngineConfig | None = None,
) -> ReleaseObjectModule:
    """*Release object*: put the held object down (goal ``object_released``).

    ``door_colours`` (room → colour, default: the office's) lets it drive back into the
    drop room where doorways are reserved (see :class:`ReleaseObjectModule`)."""
    return ReleaseObjectModule(
        door_colours=door_colours, config=config, engine_config=engine_config
    )


def avoid_obstacles(
    *, config: AvoidObstaclesConfig | None = None, engine_config: EngineConfig | None = None
) -> AvoidObstaclesModule:
    """*Avoid obstacles*: get clear of walls (goal ``clear_of_obstacles``)."""
    return AvoidObstaclesModule(config=config, engine_config=engine_config)


GRIPPING_AVOID = AvoidObstaclesConfig(front_threshold=800.0, yield_to_gripper=True)
"""The safety helper's thresholds while *find_object* runs.

The object sits in the front IR beams from about 27 mm away, just before it comes
into the gripper's reach (25 mm): with the default front threshold (300) avoid
obstacles would turn the robot away from the very object it approaches.  800 trips
at about 6 mm, which still stops the robot before a wall (the lamps, and so the
objects, stand well clear of the walls).  Once the object is in reach the helper
yields altogether: a robot that met its parcel at an angle (the object in a side
beam) would otherwise turn away from it and back toward the light for ever.
"""


MODULE_FACTORIES: Mapping[str, Callable[..., BehaviourModule]] = MappingProxyType(
    {
        ModuleName.NAVIGATE: navigate,
        ModuleName.GO_TO_ROOM: go_to_room,
        ModuleName.FIND_OBJECT: find_object,
        ModuleName.RELEASE_OBJECT: release_object,
        ModuleName.AVOID_OBSTACLES: avoid_obstacles,
        ModuleName.PARK: ParkModule,
        ModuleName.RECOVER: RecoverModule,
    }
)
"""Module name → factory (keyword parameters only); one entry per catalogue module."""

MODULE_NAMES: tuple[str, ...] = tuple(MODULE_FACTORIES)
"""The names the planner may put in a module sequence."""


class UnknownModuleError(LookupError):
    """The planner asked for a module name the registry does not have."""


def create_module(name: str, /, **params: Any) -> BehaviourModule:
    """A fresh module ``name`` built with ``params``.

    Raises :class:`UnknownModuleError` for an unknown name and ``TypeError`` /
    ``ValueError`` (naming the module) for wrong parameters.
    """
    try:
        factory = MODULE_FACTORIES[name]
    except KeyError:
        raise UnknownModuleError(
            f"unknown module {name!r}; known modules: {', '.join(MODULE_NAMES)}"
        ) from None
    try:
        return factory(**params)
    except TypeError as error:
        raise TypeError(f"module {name!r}: {error}") from error


def create_controller(
    name: str,
    /,
    *,
    engine_config: EngineConfig | None = None,
    door_colours: Mapping[str, str] | None = None,
    **params: Any,
) -> ModuleController:
    """A controller running module ``name`` (built with ``params``) with its common helpers.

    ``door_colours`` (room → colour) is what the robot knows of its office; the modules
    that find doors by colour (go_to_room, and release_object for its way back into the
    drop room) get it, the others do not need it.

    Every module gets ``recover`` (watching it: back off and turn aside when it makes
    no progress) and ``avoid_obstacles`` as its safety helpers, in that order (except
    avoid_obstacles and recover themselves); ``go_to_room`` also gets ``navigate`` as its
    fallback, which searches the corridor and leaves wrong rooms while the target door
    is out of sight.  The other modules get no fallback: navigate would lead the robot
    out of the room that find_object must search or release_object must deliver to.  find_object's
    avoid_obstacles uses :data:`GRIPPING_AVOID`, so it lets the robot close in on the
    object.
    """
    if engine_config is not None:
        params["engine_config"] = engine_config
    if door_colours is not None and name in (ModuleName.GO_TO_ROOM, ModuleName.RELEASE_OBJECT):
        params["door_colours"] = door_colours
    specific = create_module(name, **params)
    avoid_config = GRIPPING_AVOID if name == ModuleName.FIND_OBJECT else None
    safety: tuple[BehaviourModule, ...] = (
        ()
        if name in (ModuleName.AVOID_OBSTACLES, ModuleName.RECOVER)
        else (
            RecoverModule(specific, engine_config=engine_config),
            avoid_obstacles(config=avoid_config, engine_config=engine_config),
        )
    )
    fallback = (navigate(engine_config=engine_config),) if name == ModuleName.GO_TO_ROOM else ()
    return ModuleController(specific, safety=safety, fallback=fallback)
