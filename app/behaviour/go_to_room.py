"""The *go to a room* module (specific): find the target door by colour and pass it.

Goal ``in_target_room`` — true when the room tracker's ``believed_room`` is the target.

Behaviours (preconditions → add list):

* ``scan_for_target_door`` (explore): target door not seen → seen.  Turns on the spot;
  in a controller the common navigate module searches instead (see ``docs/BEHAVIOUR.md``);
* ``steer_to_target_door``: door seen, off centre, far → centred.  Turns toward it;
* ``approach_target_door``: door seen, centred, far → at the door.  Drives at it,
  slowing down as its apparent width grows;
* ``pass_through_door``: at the door, not closed → in the target room.  Drives through,
  centring between the door posts with the side IR sensors, for ``pass_steps`` after the
  door last filled the view (it leaves the image as the robot enters the frame);
* ``approach_closed_door``: target door closed, far → near;
* ``wait_at_closed_door`` (wait): target door closed and near → stops the wheels.

Vision reports a closed door as ``"black"``, so a black door is taken to be the target's
when (a) it is seen within ``closed_bearing_tolerance`` of where the target colour was
seen during the last ``closed_memory_steps`` steps (the door closed in front of the
robot), or (b) outside any room, every other door colour of the office has been seen
since the module started, so the black door can only be the target's.  While the robot
waits, the black door's position keeps refreshing (a), so the wait lasts until the door
opens.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, BehaviourRole, NetworkDefinition
from app.behaviour.module import BehaviourModule
from app.behaviour.sensing import clip_unit, ir_centring_turn, largest_door, wheels
from app.core.percept import BLACK, DoorSighting, MotorCommand, Percept

DEFAULT_DOOR_COLOURS: Mapping[str, str] = {
    "room1": "red",
    "room2": "green",
    "room3": "blue",
    "room4": "yellow",
}
"""The office's default door colours (SPEC §1); the world file may change them."""

CORRIDOR = "corridor"
"""The ``believed_room`` value the room tracker reports in the corridor."""


@dataclass(frozen=True, slots=True)
class GoToRoomConfig:
    """Gains and thresholds of *go to a room*.

    Speeds are fractions of the top wheel speed (~100 mm/s); a turn of 1 puts the wheels
    at ±1 (see :func:`~app.behaviour.sensing.wheels`).  Bearings are radians (+ left);
    widths are fractions of the image width; steps are 64 ms control cycles.
    """

    steer_gain: float = 1.0
    """Turn per radian of door bearing."""
    steer_forward: float = 0.1
    """Forward speed while turning to face the door."""
    centred_bearing: float = 0.15
    """|bearing| (rad, ~9°) under which the door counts as straight ahead."""
    approach_speed: float = 0.6
    """Forward speed toward a door that looks small (far)."""
    min_approach_speed: float = 0.2
    """Forward speed as the door's width reaches ``near_width``."""
    near_width: float = 0.7
    """Apparent width at which the robot is "at the door" (~200 mm from a 160 mm door)."""
    pass_speed: float = 0.5
    """Forward speed while passing through the door frame."""
    pass_steps: int = 90
    """Steps to keep passing after the door last filled ``near_width`` (~290 mm at 0.5)."""
    pass_steer_gain: float = 0.5
    """Turn per radian of bearing while passing (when the door is still in view)."""
    centring_gain: float = 0.0005
    """Turn per IR unit of left/right imbalance while passing (keeps off the door posts)."""
    scan_turn: float = 0.5
    """Turn on the spot while looking for the door (+ = left)."""
    closed_memory_steps: int = 60
    """How long (steps) a target sighting is remembered for recognising it turned black."""
    closed_bearing_tolerance: float = 0.35
    """|bearing difference| (rad) for a black door to be where the target was seen."""
    wait_width: float = 0.35
    """A closed target door at least this wide is "near": the robot waits there."""
    progress_width_margin: float = 0.02
    """Growth of the target door's width that counts as progress."""
    stuck_after: int = 400
    """Steps without progress before the module reports STUCK."""


def _approach(door: DoorSighting | None, config: GoToRoomConfig, forward: float) -> MotorCommand:
    if door is None:
        return MotorCommand.stop()
    # Slow down as the door grows, so the final alignment happens at low speed.
    slowing = max(0.0, 1.0 - door.width / config.near_width)
    speed = config.min_approach_speed + (forward - config.min_approach_speed) * slowing
    return wheels(speed, clip_unit(config.steer_gain * door.bearing))


def _largest_black(percept: Percept) -> DoorSighting | None:
    return largest_door(percept, BLACK)


class GoToRoomModule(BehaviourModule):
    """*Go to a room* for one target room and its door colour."""

    name = "go_to_room"

    def __init__(
        self,
        room: str,
        colour: str,
        *,
        other_colours: Collection[str] = (),
        config: GoToRoomConfig | None = None,
        engine_config: EngineConfig | None = None,
    ) -> None:
        if not room or not colour:
            raise ValueError("go_to_room needs a target room and its door colour")
        if colour == BLACK:
            raise ValueError("go_to_room: black is the colour of a closed door, not a room's")
        self.room = room
        self.colour = colour
        self.other_colours = frozenset(other_colours) - {colour}
        self.config = config if config is not None else GoToRoomConfig()
        self._forget()
        super().__init__(
            self._definition(),
            engine_config=engine_config,
            stuck_after=self.config.stuck_after,
        )

    def _definition(self) -> NetworkDefinition:
        c = self.config
        colour = self.colour

        def steer(percept: Percept) -> MotorCommand:
            door = largest_door(percept, colour)
            if door is None:
                return MotorCommand.stop()
            return wheels(c.steer_forward, clip_unit(c.steer_gain * door.bearing))

        def approach(percept: Percept) -> MotorCommand:
            return _approach(largest_door(percept, colour), c, c.approach_speed)

        def pass_through(percept: Percept) -> MotorCommand:
            door = largest_door(percept, colour)
            turn = ir_centring_turn(percept, c.centring_gain)
            if door is not None:
                turn += c.pass_steer_gain * door.bearing
            return wheels(c.pass_speed, clip_unit(turn))

        def approach_closed(percept: Percept) -> MotorCommand:
            return _approach(_largest_black(percept), c, c.approach_speed)

        def scan(_: Percept) -> MotorCommand:
            return wheels(0.0, c.scan_turn)

        def wait(_: Percept) -> MotorCommand:
            return MotorCommand.stop()

        return NetworkDefinition(
            name="go_to_room",
            propositions=(
                "in_target_room",
                "target_door_seen",
                "target_door_unseen",
                "target_door_centred",
                "target_door_off_centre",
                "target_door_far",
                "at_target_door",
                "target_door_closed",
                "target_door_not_closed",
                "closed_door_near",
                "closed_door_far",
            ),
            goals=("in_target_room",),
            behaviours=(
                Behaviour(
                    "scan_for_target_door",
                    ("target_door_unseen",),
                    ("target_door_seen",),
                    ("target_door_unseen",),
                    scan,
                    role=BehaviourRole.EXPLORE,
                ),
                Behaviour(
                    "steer_to_target_door",
                    ("target_door_off_centre", "target_door_far"),
                    ("target_door_centred",),
                    ("target_door_off_centre",),
                    steer,
                ),
                Behaviour(
                    "approach_target_door",
                    ("target_door_centred", "target_door_far"),
                    ("at_target_door",),
                    ("target_door_far",),
                    approach,
                ),
                Behaviour(
                    "pass_through_door",
                    ("at_target_door", "target_door_not_closed"),
                    ("in_target_room",),
                    ("at_target_door", "target_door_seen"),
                    pass_through,
                ),
                Behaviour(
                    "approach_closed_door",
                    ("target_door_closed", "closed_door_far"),
                    ("closed_door_near",),
                    ("closed_door_far",),
                    approach_closed,
                ),
                Behaviour(
                    "wait_at_closed_door",
                    ("target_door_closed", "closed_door_near"),
                    ("target_door_seen", "target_door_not_closed"),
                    ("target_door_closed",),
                    wait,
                    role=BehaviourRole.WAIT,
                ),
            ),
            description=f"go to {self.room} through its {self.colour} door",
        )

    def _forget(self) -> None:
        self._t = 0
        self._last_target_step: int | None = None
        self._last_target_bearing = 0.0
        self._last_near_step: int | None = None
        self._colours_seen: set[str] = set()
        self._colours_counted = 0
        self._best_width = 0.0
        self._last_room: str | None = None
        self._seen_any_room = False

    def _closed_target(self, percept: Percept) -> DoorSighting | None:
        blacks = [d for d in percept.doors if d.colour == BLACK]
        if not blacks:
            return None
        c = self.config
        recent = (
            self._last_target_step is not None
            and self._t - self._last_target_step <= c.closed_memory_steps
        )
        if recent:
            nearest = min(blacks, key=lambda d: abs(d.bearing - self._last_target_bearing))
            if abs(nearest.bearing - self._last_target_bearing) <= c.closed_bearing_tolerance:
                return nearest
        outside_rooms = percept.believed_room in (None, CORRIDOR)
        if outside_rooms and self.other_colours and self.other_colours <= self._colours_seen:
            return blacks[0]
        return None

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        self._t += 1
        self._colours_seen.update(d.colour for d in percept.doors if d.colour != BLACK)
        target = largest_door(percept, self.colour)
        closed: DoorSighting | None = None
        if target is not None:
            self._last_target_step = self._t
            self._last_target_bearing = target.bearing
            if target.width >= c.near_width:
                self._last_near_step = self._t
        else:
            closed = self._closed_target(percept)
            if closed is not None:
                # The closed door now stands where the target was: remember it there.
                self._last_target_step = self._t
                self._last_target_bearing = closed.bearing
                self._last_near_step = None
        seen = target is not None
        passing = (
            self._last_near_step is not None and self._t - self._last_near_step <= c.pass_steps
        )
        if closed is not None:
            at_door = False
        elif target is not None:
            at_door = target.width >= c.near_width
        else:
            # The door leaves the image as the robot enters its frame: keep passing.
            at_door = passing
        far = target is not None and target.width < c.near_width
        centred = target is not None and abs(target.bearing) <= c.centred_bearing
        closed_near = closed is not None and closed.width >= c.wait_width
        return {
            "in_target_room": percept.believed_room == self.room,
            "target_door_seen": seen,
            "target_door_unseen": not seen and not at_door and closed is None,
            "target_door_centred": centred,
            "target_door_off_centre": seen and not centred,
            "target_door_far": far,
            "at_target_door": at_door,
            "target_door_closed": closed is not None,
            "target_door_not_closed": closed is None,
            "closed_door_near": closed_near,
            "closed_door_far": closed is not None and not closed_near,
        }

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        progressed = False
        if not self._seen_any_room or percept.believed_room != self._last_room:
            self._seen_any_room = True
            self._last_room = percept.believed_room
            progressed = True
        if len(self._colours_seen) > self._colours_counted:
            self._colours_counted = len(self._colours_seen)
            progressed = True
        target = largest_door(percept, self.colour)
        if (
            target is not None
            and target.width > self._best_width + self.config.progress_width_margin
        ):
            self._best_width = target.width
            progressed = True
        return progressed
