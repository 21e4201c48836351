"""The *park* module (specific): a robot with no work gets out of the others' way.

A robot that finished its last delivery stands under the destination room's lamp, where
the next parcel for that room will be put down, often near the doorway other robots
pass.  *Park* drives it, from its sensors alone, to a place that has the signature of a
parking spot: the lamp dim (away from the parcels' spot), no doorway close in view, a
wall beside or ahead.  Goal ``parked``.

Behaviours (preconditions → add list):

* ``leave_lamp``: lamp near → lamp clear.  Drives on, turning away from the brighter
  half of the light sensors;
* ``turn_from_doorway``: doorway near (a door seen at least ``door_width`` wide or
  ``door_height`` tall in the last ``spin_steps`` steps) → doorway clear.  Turns on the
  spot away from the side the nearest such door is on (door to the left: turn right),
  on past the moment the door left the view and the same way round, so the robot faces
  away from it.  Turning towards the door would swing the robot's side into the door
  post beside it, and *avoid obstacles* would turn it back, step after step;
* ``drive_to_wall``: lamp clear, doorway clear, no wall near → at a wall.  Drives
  straight on until an IR sensor reads ``wall_level``.

``parked`` = lamp clear, doorway clear and at a wall; the module then stops (SUCCEEDED).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from app.behaviour.definition import Behaviour, NetworkDefinition
from app.behaviour.find_object import light_sides
from app.behaviour.module import ConfiguredModule
from app.behaviour.sensing import clip_unit, steady, wheels
from app.core.modules import ModuleName
from app.core.percept import MotorCommand, Percept

_WALL_SENSORS = (0, 1, 2, 3, 4, 5)
"""The sensors that may find the wall to park by (sides and front)."""


@dataclass(frozen=True, slots=True)
class ParkConfig:
    """Levels (0..1023, fractions of the image) and speeds (fractions of top speed)."""

    lamp_level: float = 480.0
    """The brightest light reading above this: too near the lamp (the parcels' spot);
    in the default office's rooms only the strip along the walls reads less."""
    door_width: float = 0.3
    """A door at least this wide in view: too near a doorway."""
    door_height: float = 0.9
    """A door at least this tall in view, however narrow: too near a doorway too (beside a
    doorway, by the wall it is in, the door is seen edge-on: narrow, but filling the image's
    height)."""
    wall_level: float = 150.0
    """An IR reading this high (~40 mm) means the robot stands by a wall."""
    speed: float = 0.6
    """Forward speed while leaving the lamp or driving to a wall."""
    lamp_turn: float = 0.5
    """Turn away from the lamp per unit of light imbalance (normalised)."""
    spin: float = 0.5
    """Turn on the spot away from a doorway (away from the side it is seen on)."""
    spin_steps: int = 12
    """Steps to go on turning after the doorway left the view (~1.5 rad at ``spin``)."""
    stuck_after: int = 300
    """Steps without progress before the module reports STUCK."""


class ParkModule(ConfiguredModule[ParkConfig]):
    """*Park*: out of the lamp's light and the doorways, by a wall."""

    name = ModuleName.PARK
    config_type = ParkConfig

    def _definition(self) -> NetworkDefinition:
        c = self.config

        def leave_lamp(percept: Percept) -> MotorCommand:
            left, right = light_sides(percept)
            total = max(left + right, 1.0)
            # Brighter on the left: turn right (negative), and the other way round.
            return wheels(c.speed, clip_unit(-c.lamp_turn * (left - right) / total - 0.2))

        def turn_from_doorway(_: Percept) -> MotorCommand:
            return wheels(0.0, self._door_turn * c.spin)

        drive_to_wall = steady(c.speed, 0.0)

        return NetworkDefinition(
            name=ModuleName.PARK,
            propositions=(
                "parked",
                "lamp_near",
                "lamp_clear",
                "doorway_near",
                "doorway_clear",
                "at_wall",
                "away_from_wall",
            ),
            goals=("parked",),
            behaviours=(
                Behaviour("leave_lamp", ("lamp_near",), ("lamp_clear",), (), leave_lamp),
                Behaviour(
                    "turn_from_doorway",
                    ("doorway_near",),
                    ("doorway_clear",),
                    (),
                    turn_from_doorway,
                ),
                Behaviour(
                    "drive_to_wall",
                    ("lamp_clear", "doorway_clear", "away_from_wall"),
                    ("at_wall", "parked"),
                    ("away_from_wall",),
                    drive_to_wall,
                ),
            ),
            description="park out of the lamp's light and the doorways, by a wall",
        )

    def _forget(self) -> None:
        self._lowest_light: float | None = None
        self._t = 0
        self._door_step: int | None = None
        self._door_turn = 1.0  # +1 turns left, -1 right (away from the last doorway)

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        self._t += 1
        lamp = max(percept.light) > c.lamp_level
        near = [d for d in percept.doors if d.width >= c.door_width or d.height >= c.door_height]
        if near:
            # Turn away from the side the doorway is on, and keep that way once it has left
            # the view (turning towards it brings its door post into the IR's way).
            self._door_turn = -1.0 if near[0].bearing >= 0.0 else 1.0
            self._door_step = self._t
        doorway = self._door_step is not None and self._t - self._door_step <= c.spin_steps
        wall = max(percept.ir[i] for i in _WALL_SENSORS) >= c.wall_level
        return {
            "parked": not lamp and not doorway and wall,
            "lamp_near": lamp,
            "lamp_clear": not lamp,
            "doorway_near": doorway,
            "doorway_clear": not doorway,
            "at_wall": wall,
            "away_from_wall": not wall,
        }

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        light = max(percept.light)
        if self._lowest_light is None or light < self._lowest_light - 20.0:
            self._lowest_light = light
            return True
        return state["at_wall"]
