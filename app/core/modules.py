"""The module catalogue: every behaviour-network module by name, with what the planner
needs to know about it.

This is the one home of the module vocabulary.  The behaviour package builds the
networks behind each name, the library validates command definitions against
:data:`CATALOGUE`, the planner's estimates ask :func:`place_after` where a module leaves
the robot, and the worker and the API speak of modules by :class:`ModuleName`.

Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from types import MappingProxyType


class ModuleName(StrEnum):
    """The behaviour-network modules a robot can run."""

    NAVIGATE = "navigate"
    """Common: leave the current room for the corridor, scanning for doors."""
    GO_TO_ROOM = "go_to_room"
    """Specific: find the target room's door by colour, pass it; wait at it when closed."""
    FIND_OBJECT = "find_object"
    """Specific: search the room, follow the light to the object and grip it."""
    RELEASE_OBJECT = "release_object"
    """Specific: carry the held object on to the room's lamp and put it down."""
    AVOID_OBSTACLES = "avoid_obstacles"
    """Common: keep clear of walls and obstacles from the IR sensors (never planned alone)."""
    PARK = "park"
    """Specific: a robot with no work leaves the lamp and the doorways and stops by a wall."""
    RECOVER = "recover"
    """Common: back off and turn aside when a module makes no progress (never planned alone)."""


class Ends(StrEnum):
    """Where a module leaves the robot when it succeeds."""

    ROOM_PARAM = "room_param"
    """In the room named by its ``room`` parameter."""
    CORRIDOR = "corridor"
    """In the corridor."""
    SAME_PLACE = "same_place"
    """Where it started (it works inside one room)."""


@dataclass(frozen=True, slots=True)
class ModuleSpec:
    """What the planner knows about a module.

    ``params`` are the parameters it requires (and the only ones it accepts);
    ``grip_delta`` is how it changes the number of objects the robot holds (+1 grips,
    −1 lets go); ``needs_free_hand`` is True when it can only start with room in the
    gripper; ``plannable`` is False for modules that only ever run as part of others;
    ``reflex`` is True for the one that takes the wheels for a few steps at a time
    whatever the work (keeping clear of obstacles), which is not a change of work.
    """

    name: ModuleName
    params: tuple[str, ...]
    grip_delta: int
    ends: Ends
    plannable: bool = True
    reflex: bool = False

    @property
    def needs_free_hand(self) -> bool:
        """True when the module picks something up."""
        return self.grip_delta > 0


CORRIDOR = "corridor"
"""The place name of the corridor (the aisle every room's door opens onto)."""

CATALOGUE: Mapping[ModuleName, ModuleSpec] = MappingProxyType(
    {
        ModuleName.NAVIGATE: ModuleSpec(ModuleName.NAVIGATE, (), 0, Ends.CORRIDOR),
        ModuleName.GO_TO_ROOM: ModuleSpec(ModuleName.GO_TO_ROOM, ("room",), 0, Ends.ROOM_PARAM),
        ModuleName.FIND_OBJECT: ModuleSpec(ModuleName.FIND_OBJECT, (), 1, Ends.SAME_PLACE),
        ModuleName.RELEASE_OBJECT: ModuleSpec(ModuleName.RELEASE_OBJECT, (), -1, Ends.SAME_PLACE),
        ModuleName.AVOID_OBSTACLES: ModuleSpec(
            ModuleName.AVOID_OBSTACLES, (), 0, Ends.SAME_PLACE, plannable=False, reflex=True
        ),
        ModuleName.PARK: ModuleSpec(ModuleName.PARK, (), 0, Ends.SAME_PLACE, plannable=False),
        ModuleName.RECOVER: ModuleSpec(ModuleName.RECOVER, (), 0, Ends.SAME_PLACE, plannable=False),
    }
)
"""Every module by name."""

PLANNABLE: tuple[ModuleName, ...] = tuple(n for n, s in CATALOGUE.items() if s.plannable)
"""The modules a command definition may use, in catalogue order."""


def spec(name: str) -> ModuleSpec | None:
    """The catalogue entry of ``name``, or None for a name that is not a module."""
    try:
        return CATALOGUE[ModuleName(name)]
    except ValueError:
        return None


def place_after(name: str, params: Mapping[str, str], origin: str | None) -> str | None:
    """Where the robot is after module ``name`` succeeds, having started at ``origin``."""
    entry = spec(name)
    if entry is None or entry.ends is Ends.SAME_PLACE:
        return origin
    if entry.ends is Ends.CORRIDOR:
        return CORRIDOR
    return params.get("room", origin)


__all__ = [
    "CATALOGUE",
    "CORRIDOR",
    "PLANNABLE",
    "Ends",
    "ModuleName",
    "ModuleSpec",
    "place_after",
    "spec",
]
