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
* ``slide_to_door``: an oblique approach met the wall beside the door (side IR, door
  recently seen but not yet wide) → beside the doorway.  Follows the wall at a fixed IR
  distance until the 90° sensor on the wall side looks into the doorway, then drives
  on ``gap_steps`` so the robot stands in front of the door's middle;
* ``turn_into_door``: beside the doorway → the door centred.  Turns on the spot toward
  the wall side until the door fills the view, then the approach and the passage
  follow, square to the door frame;
* ``approach_closed_door``: target door closed, far → near;
* ``wait_at_closed_door`` (wait): target door closed and near → stops the wheels;
* ``wait_for_door`` (wait, only where doorways are reserved): the doorway is held by
  another robot → the doorway granted.  Backs off while the door looks near (clear of
  the doorway's approach, stopping at anything behind), else stands still.  Every
  behaviour that drives at or through the door then needs ``door_granted``.

Where the office reserves doorways (:attr:`~app.core.percept.Percept.door_granted` is
not ``None``), the module asks for its target's doorway
(:attr:`~app.core.percept.MotorCommand.door_request`) from the first sighting of the
target door at least ``request_width`` wide until it is in the target room (or
``request_hold_steps`` after the last sighting); its network gains ``door_granted`` /
``door_not_granted`` and ``wait_for_door`` on the first such percept.  Elsewhere (a solo
robot) the network is exactly the one above.

Vision reports a closed door as ``"black"``, whatever its room, so the module tells
closed doors apart by where they are.  Each door it recognises by colour is marked at
the place it estimates for it: the robot's odometry (its own dead reckoning,
:attr:`~app.core.percept.Percept.odometry`) plus the sighting's bearing and a range
from the door's apparent height (``range_height`` / height).  A black door is taken to
be the target's when

(a) its estimated place is within ``mark_tolerance`` of the target door's mark, made
    during the last ``closed_memory_steps`` steps (the door closed in front of the
    robot, or the robot turned away and back), or
(b) outside any room, every other door colour of the office has been seen since the
    module started and the black door lies at none of their marks: it can only be
    the target's.

A black door at another door's mark is that door: the robot passes it by.  While the
robot waits, the black door's sightings keep refreshing the target's mark (a), so the
wait lasts until the door opens.  Only sensor values go into the marks; odometry drifts,
which is why marks age out (a) and tolerances grow with range.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, replace

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, BehaviourRole, NetworkDefinition
from app.behaviour.doorway import doorway_wait
from app.behaviour.module import BehaviourModule, Proposal
from app.behaviour.sensing import clip_unit, ir_centring_turn, largest_door, wheels
from app.core.modules import CORRIDOR, ModuleName
from app.core.percept import BLACK, DoorSighting, MotorCommand, Percept

DEFAULT_DOOR_COLOURS: Mapping[str, str] = {
    "room1": "red",
    "room2": "green",
    "room3": "blue",
    "room4": "yellow",
}
"""The office's default door colours (SPEC §1); the world file may change them."""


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
    approach_speed: float = 0.9
    """Forward speed toward a door that looks small (far)."""
    min_approach_speed: float = 0.3
    """Forward speed as the door's width reaches ``near_width``."""
    near_width: float = 0.7
    """Apparent width at which the robot is "at the door" (~200 mm from a 160 mm door)."""
    pass_speed: float = 0.7
    """Forward speed while passing through the door frame."""
    pass_steps: int = 60
    """Steps to keep passing after the door last filled ``near_width`` (~270 mm at 0.7)."""
    pass_steer_gain: float = 0.5
    """Turn per radian of bearing while passing (when the door is still in view)."""
    centring_gain: float = 0.0005
    """Turn per IR unit of left/right imbalance while passing (keeps off the door posts)."""
    scan_turn: float = 0.5
    """Turn on the spot while looking for the door (+ = left)."""
    closed_memory_steps: int = 200
    """How long (steps) a door's mark is trusted (odometry drifts): a black door is told
    apart only by marks at most this old."""
    range_height: float = 220.0
    """Range (mm) times apparent height: a door seen 0.2 of the image tall is ~1100 mm off."""
    min_range: float = 150.0
    """Nearer than this the door fills the image's height: ranges are clipped to it."""
    mark_tolerance: float = 160.0
    """Two estimated door places nearer than this (mm) are the same door ..."""
    mark_tolerance_per_mm: float = 0.3
    """... or nearer than this fraction of the farther one's range (ranges err with distance)."""
    wait_width: float = 0.35
    """A closed target door at least this wide is "near": the robot waits there."""
    progress_width_margin: float = 0.02
    """Growth of the target door's width that counts as progress."""
    stuck_after: int = 400
    """Steps without progress before the module reports STUCK."""
    wall_level: float = 60.0
    """A side IR reading (left or right half, 45°/90° sensors) this high means a wall
    alongside (~45 mm from the rim): an oblique approach has met the door's wall."""
    slide_speed: float = 0.6
    """Forward speed while sliding along the wall toward the door."""
    slide_setpoint: float = 150.0
    """Side IR reading the slide keeps (~36 mm from the rim)."""
    slide_gain: float = 0.002
    """Turn per IR unit of error from ``slide_setpoint`` while sliding."""
    gap_level: float = 15.0
    """The 90° sensor on the wall side below this means it looks into the doorway."""
    gap_steps: int = 14
    """Steps to drive on after the doorway opened beside the robot (~55 mm at 0.6),
    so the robot stands in front of the door's middle before it turns in."""
    turn_in_speed: float = 0.6
    """Turn on the spot toward the doorway after the slide."""
    slide_max_steps: int = 80
    """A slide that has found no doorway after this many steps (~300 mm) is given up."""
    slide_min_width: float = 0.1
    """Only a door that looked at least this wide (near) may start a slide."""
    slide_memory_steps: int = 15
    """A target sighting at most this old may start a slide."""
    request_width: float = 0.12
    """Where doorways are reserved: a target door seen at least this wide (about a metre
    off) makes the robot ask for its doorway."""
    request_hold_steps: int = 100
    """... and it keeps asking this long after such a sighting (the door leaves the view
    as the robot passes), until it is in the target room."""
    back_off_width: float = 0.45
    """Waiting for a doorway held by another robot, a target door at least this wide is
    too near (in the way of the robot coming through): back off."""
    back_off_speed: float = 0.3
    """Reverse speed of that back-off."""
    back_clear_level: float = 60.0
    """... which stops when a rear IR sensor reads this high (a wall or robot behind)."""


def _approach(door: DoorSighting | None, config: GoToRoomConfig, forward: float) -> MotorCommand:
    if door is None:
        return MotorCommand.stop()
    # Slow down as the door grows, so the final alignment happens at low speed.
    slowing = max(0.0, 1.0 - door.width / config.near_width)
    speed = config.min_approach_speed + (forward - config.min_approach_speed) * slowing
    return wheels(speed, clip_unit(config.steer_gain * door.bearing))


def _largest_black(percept: Percept) -> DoorSighting | None:
    return largest_door(percept, BLACK)


def _side_wall(percept: Percept, side: int) -> float:
    """The nearer-wall reading on one side: ``side`` +1 left (sensors 0, 1), -1 right (4, 5)."""
    ir = percept.ir
    return max(ir[0], ir[1]) if side > 0 else max(ir[4], ir[5])


class GoToRoomModule(BehaviourModule):
    """*Go to a room* for one target room and its door colour."""

    name = ModuleName.GO_TO_ROOM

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
        self._shared_doors = False
        super().__init__(
            self._definition(),
            engine_config=engine_config,
            stuck_after=self.config.stuck_after,
        )

    def _share_doors(self) -> None:
        """Switch to the network for an office that reserves doorways (module docstring)."""
        self._shared_doors = True
        self._rebuild(self._definition(shared_doors=True))

    def propose(self, percept: Percept) -> Proposal:
        proposal = super().propose(percept)
        if not self._requesting:
            return proposal
        return replace(proposal, command=replace(proposal.command, door_request=self.room))

    def _definition(self, *, shared_doors: bool = False) -> NetworkDefinition:
        c = self.config
        colour = self.colour
        granted: tuple[str, ...] = ("door_granted",) if shared_doors else ()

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

        def slide(percept: Percept) -> MotorCommand:
            side = self._slide_side
            if self._gap_step is not None:
                # The wall beside has opened into the doorway: go straight on.
                return wheels(c.slide_speed, 0.0)
            error = c.slide_setpoint - _side_wall(percept, side)
            # side +1 (wall on the left): too close (error < 0) turns right.
            return wheels(c.slide_speed, clip_unit(side * c.slide_gain * error))

        def turn_in(_: Percept) -> MotorCommand:
            return wheels(0.0, self._slide_side * c.turn_in_speed)

        def wait(_: Percept) -> MotorCommand:
            return MotorCommand.stop()

        door_behaviours = doorway_wait(
            "wait_for_door",
            lambda percept: largest_door(percept, colour),
            back_off_width=c.back_off_width,
            back_clear_level=c.back_clear_level,
            back_off_speed=c.back_off_speed,
            shared_doors=shared_doors,
        )
        return NetworkDefinition(
            name=ModuleName.GO_TO_ROOM,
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
                "beside_door_wall",
                "beside_doorway",
                *(("door_granted", "door_not_granted") if shared_doors else ()),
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
                    ("target_door_off_centre", "target_door_far", *granted),
                    ("target_door_centred",),
                    ("target_door_off_centre",),
                    steer,
                ),
                Behaviour(
                    "approach_target_door",
                    ("target_door_centred", "target_door_far", *granted),
                    ("at_target_door",),
                    ("target_door_far",),
                    approach,
                ),
                Behaviour(
                    "pass_through_door",
                    ("at_target_door", "target_door_not_closed", *granted),
                    ("in_target_room",),
                    ("at_target_door", "target_door_seen"),
                    pass_through,
                ),
                Behaviour(
                    "slide_to_door",
                    ("beside_door_wall", *granted),
                    ("beside_doorway",),
                    ("beside_door_wall",),
                    slide,
                ),
                Behaviour(
                    "turn_into_door",
                    ("beside_doorway", *granted),
                    ("target_door_centred",),
                    ("beside_doorway",),
                    turn_in,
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
                *door_behaviours,
            ),
            description=f"go to {self.room} through its {self.colour} door",
        )

    def _forget(self) -> None:
        self._t = 0
        self._last_target_step: int | None = None
        self._last_target_bearing = 0.0
        self._last_target_width = 0.0
        self._last_near_step: int | None = None
        self._colours_seen: set[str] = set()
        self._colours_counted = 0
        self._best_width = 0.0
        self._best_closed_width = 0.0
        self._closed_now: DoorSighting | None = None
        self._last_room: str | None = None
        self._seen_any_room = False
        self._slide_side = 0
        self._slide_start = 0
        self._gap_step: int | None = None
        self._marks: dict[str, tuple[float, float, int]] = {}
        self._want_step: int | None = None
        self._requesting = False

    def _place(self, percept: Percept, door: DoorSighting) -> tuple[float, float, float]:
        """Where ``door`` is, estimated in the odometry frame: ``(x, y, range)`` in mm."""
        c = self.config
        x, y, heading = percept.odometry
        reach = c.range_height / max(door.height, 1e-3)
        reach = max(reach, c.min_range)
        direction = heading + door.bearing
        return (x + reach * math.cos(direction), y + reach * math.sin(direction), reach)

    def _mark(self, colour: str, place: tuple[float, float, float]) -> None:
        self._marks[colour] = (place[0], place[1], self._t)

    def _identify(self, place: tuple[float, float, float]) -> str | None:
        """The colour of the door whose recent mark lies at ``place``, or ``None``."""
        c = self.config
        best: str | None = None
        best_gap = math.inf
        for colour, (mx, my, t) in self._marks.items():
            if self._t - t > c.closed_memory_steps:
                continue
            gap = math.hypot(place[0] - mx, place[1] - my)
            if gap < best_gap:
                best, best_gap = colour, gap
        tolerance = max(c.mark_tolerance, c.mark_tolerance_per_mm * place[2])
        return best if best_gap <= tolerance else None

    def _update_slide(self, percept: Percept, target: DoorSighting | None) -> None:
        """Start, advance or end the slide along the door's wall (see the module docstring)."""
        c = self.config
        if target is not None and target.width >= c.near_width:
            self._slide_side = 0  # square in front of the door: the approach takes over
            return
        if self._slide_side == 0:
            recent = (
                self._last_target_step is not None
                and self._t - self._last_target_step <= c.slide_memory_steps
            )
            passing = (
                self._last_near_step is not None and self._t - self._last_near_step <= c.pass_steps
            )
            if not recent or passing:
                return
            left = _side_wall(percept, 1)
            right = _side_wall(percept, -1)
            if max(left, right) < c.wall_level:
                return
            side = 1 if left >= right else -1
            # The door must lie on the wall's side (or ahead), not across the corridor.
            if (
                side * self._last_target_bearing < 0.0
                or self._last_target_width < c.slide_min_width
            ):
                return
            self._slide_side = side
            self._slide_start = self._t
            self._gap_step = None
            return
        side = self._slide_side
        if self._t - self._slide_start > c.slide_max_steps:
            self._slide_side = 0
            return
        if self._gap_step is None:
            beside = percept.ir[0] if side > 0 else percept.ir[5]
            if beside < c.gap_level and self._t - self._slide_start > 2:
                self._gap_step = self._t
        elif (
            self._t - self._gap_step > c.gap_steps
            and target is not None
            and abs(target.bearing) <= c.centred_bearing
        ):
            self._slide_side = 0  # turned in and facing the door

    def _closed_target(self, percept: Percept) -> DoorSighting | None:
        """The black door that is the target's, told apart by place (see the docstring)."""
        outside_rooms = percept.believed_room in (None, CORRIDOR)
        eliminated = (
            outside_rooms
            and bool(self.other_colours)
            and (self.other_colours <= self._colours_seen)
        )
        unknown: tuple[DoorSighting, tuple[float, float, float]] | None = None
        for door in percept.doors:
            if door.colour != BLACK:
                continue
            place = self._place(percept, door)
            which = self._identify(place)
            if which == self.colour:
                self._mark(self.colour, place)
                return door
            if which is None and eliminated and unknown is None:
                unknown = (door, place)
        if unknown is None:
            return None
        self._mark(self.colour, unknown[1])
        return unknown[0]

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        self._t += 1
        for door in percept.doors:
            if door.colour != BLACK:
                self._colours_seen.add(door.colour)
                self._mark(door.colour, self._place(percept, door))
        target = largest_door(percept, self.colour)
        closed: DoorSighting | None = None
        if target is not None:
            self._last_target_step = self._t
            self._last_target_bearing = target.bearing
            self._last_target_width = target.width
            if target.width >= c.near_width:
                self._last_near_step = self._t
        else:
            closed = self._closed_target(percept)
            if closed is not None:
                # The closed door now stands where the target was.
                self._last_target_step = self._t
                self._last_target_bearing = closed.bearing
                self._last_near_step = None
        self._closed_now = closed
        if closed is None:
            self._update_slide(percept, target)
        else:
            self._slide_side = 0
        sliding = self._slide_side != 0
        turning_in = (
            sliding and self._gap_step is not None and self._t - self._gap_step > c.gap_steps
        )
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
        far = target is not None and target.width < c.near_width and not sliding
        centred = target is not None and abs(target.bearing) <= c.centred_bearing
        closed_near = closed is not None and closed.width >= c.wait_width
        in_room = percept.believed_room == self.room
        doors: dict[str, bool] = {}
        if percept.door_granted is not None:
            if not self._shared_doors:
                self._share_doors()
            if closed is None and (
                (target is not None and target.width >= c.request_width) or sliding
            ):
                self._want_step = self._t
            waiting = self._requesting and not percept.door_granted
            if waiting:
                self._want_step = self._t  # keep the place in the queue
            self._requesting = (
                not in_room
                and self._want_step is not None
                and self._t - self._want_step <= c.request_hold_steps
            )
            blocked = self._requesting and waiting
            doors = {"door_granted": not blocked, "door_not_granted": blocked}
        return {
            **doors,
            "in_target_room": in_room,
            "target_door_seen": seen,
            "target_door_unseen": not seen and not at_door and closed is None and not sliding,
            "target_door_centred": centred,
            "target_door_off_centre": seen and not centred and not sliding,
            "target_door_far": far,
            "at_target_door": at_door,
            "target_door_closed": closed is not None,
            "target_door_not_closed": closed is None,
            "closed_door_near": closed_near,
            "closed_door_far": closed is not None and not closed_near,
            "beside_door_wall": sliding and not turning_in,
            "beside_doorway": turning_in,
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
        closed = self._closed_now
        if (
            closed is not None
            and closed.width > self._best_closed_width + self.config.progress_width_margin
        ):
            # Nearing the target's closed door is progress too (the wait comes next).
            self._best_closed_width = closed.width
            progressed = True
        return progressed
