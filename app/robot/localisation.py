"""The room tracker: which room the robot believes it is in, from door colours alone.

Like the paper's robot, the tracker has no map.  Its only prior knowledge is which
door colour belongs to which room, and its inputs are what the robot itself has:
the camera's door sightings, the IR readings and its own motor commands (which it
integrates as rough odometry).  Ground truth never reaches it.

Two observations move the belief:

* **Passing a door.**  A door of colour C seen large and centred means the robot
  faces the doorway up close.  Because each face of a doorway shows its colour, the
  colour fills the view until the camera (at the robot's centre) crosses the
  doorway's line, and then it is gone at once.  If C vanishes from one step to the
  next while the robot drives forward, and the robot then keeps going forward
  ``confirm_distance`` mm without turning away or pressing against something (front
  IR), it has passed the door: corridor → room(C), room(C) → corridor.  Passing a
  door from anywhere else (or from an unknown place) leaves the belief unknown.
* **Seeing two colours.**  From inside a room only that room's doorway is visible,
  so seeing two different door colours since the last door passed (the passed
  door's colour included) means the robot is in the corridor.
* **Seeing one colour only.**  The converse: from the corridor a full turn shows two
  door colours, so a robot that believes it is in the corridor but has turned
  ``lone_turn`` radians round (net, one way: steering to and fro does not add up)
  seeing no door colour but C is in room(C).  This mends a
  passage the passage rule could not see: backing into a room through its doorway
  (a robot backs off from another), or a door's colour hidden by another robot in the
  doorway as the robot drove at it.

A closed (black) door ends an approach: nothing is passed through a closed door.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.core.percept import BLACK, DoorSighting, MotorCommand
from app.robot.khepera import KHEPERA_II, RobotSpec


@dataclass(frozen=True, slots=True)
class TrackerConfig:
    """Thresholds of the room tracker (fractions of the image, radians, mm, IR units)."""

    large_width: float = 0.7
    """A door at least this wide in the image is close in front of the robot."""
    centred: float = 0.35
    """... and its bearing within this (radians) of straight ahead."""
    confirm_distance: float = 60.0
    """Forward travel (mm) after the doorway vanished that confirms a passage."""
    max_turn: float = 0.6
    """Turning more than this (radians) while crossing means the robot turned away."""
    blocked_ir: float = 600.0
    """Front IR above this: pressing against something, so commanded travel is not real."""
    lone_turn: float = 4.0 * math.pi
    """Net turning (radians, one way round) with one door colour C the only one seen
    that shows a robot believing the corridor it is in room(C) (two full turns: from
    the corridor one turn shows two colours)."""


_IDLE = "idle"
_APPROACH = "approach"
_CROSSING = "crossing"


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class RoomTracker:
    """Tracks the believed room from door sightings, IR readings and motor commands.

    ``colour_to_room`` maps door colours to room names (``World.colour_to_room()``);
    ``corridor`` is the corridor's name; ``dt`` is the control step in seconds.
    ``belief`` is the starting belief (``None`` = unknown).  Call :meth:`update`
    once per step, after the step's command has been executed.
    """

    def __init__(
        self,
        colour_to_room: Mapping[str, str],
        *,
        corridor: str = "corridor",
        dt: float = 0.064,
        robot: RobotSpec = KHEPERA_II,
        config: TrackerConfig | None = None,
        belief: str | None = None,
    ) -> None:
        self.colour_to_room = dict(colour_to_room)
        self.room_colour = {room: colour for colour, room in self.colour_to_room.items()}
        self.corridor = corridor
        self.dt = dt
        self.robot = robot
        self.config = config or TrackerConfig()
        self._belief = belief
        self._phase = _IDLE
        self._colour: str | None = None
        self._heading = 0.0
        self._x = 0.0
        self._y = 0.0
        self._ref_heading = 0.0
        self._progress = 0.0
        self._from: str | None = None
        self._last_passed: str | None = self.room_colour.get(belief) if belief is not None else None
        self._seen: set[str] = set()
        self._lone: str | None = None
        self._lone_turn = 0.0

    @property
    def belief(self) -> str | None:
        """The believed room: the corridor's name, a room name, or ``None`` when unknown."""
        return self._belief

    @property
    def odometry(self) -> tuple[float, float, float]:
        """Dead reckoning from the wheel speeds: ``(x, y, heading)`` in the tracker's own frame.

        Travel while the front IR says the robot presses against something is not
        counted (the wheels turn, the robot does not move).
        """
        return (self._x, self._y, self._heading)

    def update(
        self, doors: Sequence[DoorSighting], ir: Sequence[float], command: MotorCommand
    ) -> str | None:
        """Take one step's sightings and IR after ``command`` ran; return the new belief."""
        cfg = self.config
        v, w = self.robot.body_velocity(command.left, command.right)
        mid_heading = self._heading + w * self.dt / 2.0
        self._heading = _wrap(self._heading + w * self.dt)
        forward = v * self.dt * math.cos(_wrap(mid_heading - self._ref_heading))
        blocked = max(ir[2], ir[3]) > cfg.blocked_ir if len(ir) >= 4 else False
        if not (blocked and v > 0.0):
            self._x += v * self.dt * math.cos(mid_heading)
            self._y += v * self.dt * math.sin(mid_heading)

        self._note_colours(doors)
        self._note_lone_colour(doors, w * self.dt)
        large = [
            s
            for s in doors
            if s.colour != BLACK and s.width >= cfg.large_width and abs(s.bearing) <= cfg.centred
        ]
        black_large = any(s.colour == BLACK and s.width >= cfg.large_width for s in doors)
        visible = {s.colour for s in doors}

        if large:
            best = max(large, key=lambda s: s.width)
            self._phase = _APPROACH
            self._colour = best.colour
            self._ref_heading = self._heading
            self._progress = 0.0
        elif self._phase == _APPROACH:
            if self._colour not in visible and not black_large and v > 0.0:
                self._phase = _CROSSING
                self._from = self._belief
                self._progress = max(0.0, forward)
            else:
                self._phase = _IDLE
        elif self._phase == _CROSSING:
            turned = abs(_wrap(self._heading - self._ref_heading))
            if self._colour in visible or black_large or turned > cfg.max_turn:
                self._phase = _IDLE
            else:
                if not blocked:
                    self._progress += forward
                if self._progress >= cfg.confirm_distance:
                    self._passed()
        return self._belief

    def _note_colours(self, doors: Sequence[DoorSighting]) -> None:
        for s in doors:
            if s.colour in self.colour_to_room:
                self._seen.add(s.colour)
        known = set(self._seen)
        if self._last_passed is not None:
            known.add(self._last_passed)
        if len(known) >= 2:
            self._belief = self.corridor

    def _note_lone_colour(self, doors: Sequence[DoorSighting], turned: float) -> None:
        """The one-colour rule (module docstring); ``turned``: this step's heading change."""
        colours = {s.colour for s in doors if s.colour in self.colour_to_room}
        if colours and colours != {self._lone}:
            self._lone = colours.pop() if len(colours) == 1 else None
            self._lone_turn = 0.0
            return
        self._lone_turn += turned
        if (
            self._belief == self.corridor
            and self._lone is not None
            and abs(self._lone_turn) >= self.config.lone_turn
        ):
            self._belief = self.colour_to_room.get(self._lone)
            self._last_passed = self._lone
            self._seen = set()
            self._lone_turn = 0.0

    def _passed(self) -> None:
        colour = self._colour
        assert colour is not None
        room = self.colour_to_room.get(colour)
        # Decide from where the robot was when it entered the doorway: the two-colour
        # rule may already have noticed the corridor while it was still crossing.
        if self._from == self.corridor:
            self._belief = room
        elif self._from is not None and self._from == room:
            self._belief = self.corridor
        else:
            self._belief = None
        self._last_passed = colour
        self._seen = set()
        self._phase = _IDLE
        self._colour = None
        self._progress = 0.0

    def state(self) -> dict[str, Any]:
        """A JSON-serialisable copy of the tracker's state (see :meth:`load_state`)."""
        return {
            "belief": self._belief,
            "phase": self._phase,
            "colour": self._colour,
            "heading": self._heading,
            "x": self._x,
            "y": self._y,
            "ref_heading": self._ref_heading,
            "progress": self._progress,
            "from": self._from,
            "last_passed": self._last_passed,
            "seen": sorted(self._seen),
            "lone": self._lone,
            "lone_turn": self._lone_turn,
        }

    def load_state(self, state: Mapping[str, Any]) -> None:
        """Restore a state produced by :meth:`state`."""
        self._belief = state["belief"]
        self._phase = str(state["phase"])
        self._colour = state["colour"]
        self._heading = float(state["heading"])
        # States saved before odometry had a position start it at the origin.
        self._x = float(state.get("x", 0.0))
        self._y = float(state.get("y", 0.0))
        self._ref_heading = float(state["ref_heading"])
        self._progress = float(state["progress"])
        self._from = state["from"]
        self._last_passed = state["last_passed"]
        self._seen = set(state["seen"])
        # States saved before the one-colour rule start it afresh.
        self._lone = state.get("lone")
        self._lone_turn = float(state.get("lone_turn", 0.0))
