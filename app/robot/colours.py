"""The colours of the simulated office, shared by the camera, vision and renderer.

Door colours are the only saturated colours in the world, so vision can tell them
from everything else by hue and saturation alone.  Walls, floor and ceiling are
unsaturated greys; a closed door is black.  All values are OpenCV BGR, 0..255.
"""

from __future__ import annotations

from typing import Final

BGR = tuple[int, int, int]

DOOR_COLOURS: Final[dict[str, BGR]] = {
    "red": (30, 30, 220),
    "yellow": (30, 220, 230),
    "green": (40, 200, 40),
    "cyan": (220, 210, 30),
    "blue": (220, 60, 30),
    "magenta": (210, 40, 210),
}
"""Colours a door may have, by name.  Hues are spaced widely (about 60° apart) so
camera noise and shading never move one colour into another's hue band."""

CLOSED_DOOR: Final[BGR] = (15, 15, 15)
"""A closed door, seen from either side."""

WALL: Final[BGR] = (205, 205, 200)
"""Light grey walls; unsaturated, so never mistaken for a door."""

CEILING: Final[BGR] = (120, 120, 120)
"""What the camera sees above the walls."""

FLOOR: Final[BGR] = (95, 100, 100)
"""What the camera sees below the walls (the floor itself carries no features)."""

FLOOR_TOP_DOWN: Final[BGR] = (250, 250, 250)
"""The floor in the top-down picture."""


ROBOT_BODY: Final[BGR] = (140, 140, 140)
"""Another robot, as a camera sees it: mid grey, unsaturated and far brighter than a
closed door, so vision never takes a robot for a door of any colour."""
