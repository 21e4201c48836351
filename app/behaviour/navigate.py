"""The *navigate* module (common): out of rooms and along the corridor, scanning for doors.

Goal ``in_corridor`` — true when ``believed_room`` is ``"corridor"``.  As a specific
module (first in a delivery's sequence) it brings the robot out of whatever room it is
in; as a common module it does the searching for *go to a room* (see the controller).

Its time alternates ``cruise_steps`` steps of driving with ``scan_steps`` steps of
turning on the spot (about one full turn), so the camera, which sees only 60° ahead,
sweeps both corridor walls regularly.

Behaviours (preconditions → add list):

* ``exit_room``: in a room, an open door seen (from inside, any door is the room's
  own exit) → in the corridor.  Steers at it, then drives through, centring on IR,
  and on for ``clear_steps`` after the room tracker reports the corridor, so the robot
  (and a held object) is clear of the door frame when the goal holds;
* ``approach_closed_exit`` / ``wait_at_closed_exit`` (wait): in a room whose only door
  in view is black → drive up to it, then stop in front of it until it opens;
* ``look_for_exit`` / ``wander_room``: in a room, no door seen → turn / drive (by phase);
* ``scan_corridor`` / ``cruise_corridor``: outside rooms → turn / drive.

With the room unknown (a robot put down without being told where), the robot first
scans, as in the corridor; if a full turn has not shown it the corridor (two door
colours), it acts as in a room and leaves through the door it sees.  Once that door has
filled the view and vanished at once (the camera crossed its line) and the robot has
driven on ``clear_steps``, it looks around afresh in the same way, instead of taking the
door behind it for the exit again.

Leaving a room it knows, a passage back into that room which the tracker reports within
``pass_steps`` of reporting the corridor is doubted (see :meth:`NavigateModule._doubt`):
the robot finishes clearing the door frame (and drives on while an IR sensor still reads
above ``look_clear_level``, at most ``clear_steps`` more), then scans once as outside rooms;
still believing the room afterwards, it acts as in it.  Where the office reserves doorways
(several robots) the passage is not doubted: with other robots about the look cost more than
it saved (docs/BEHAVIOUR.md).

Where the office reserves doorways (:attr:`~app.core.percept.Percept.door_granted` is
not ``None``), the robot in a room it knows asks for that room's doorway from the first
sighting of the exit at least ``request_width`` wide until it has cleared the frame;
``exit_room`` then needs ``door_granted``, and ``wait_for_exit`` (wait; precondition
``door_not_granted``) backs off from a near exit or stands still until the robot coming
through has passed.  Elsewhere the network is exactly the one above.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from app.behaviour.definition import Behaviour, BehaviourRole, NetworkDefinition
from app.behaviour.doorway import doorway_wait
from app.behaviour.module import ConfiguredModule, Proposal
from app.behaviour.sensing import (
    clip_unit,
    ir_centring_turn,
    largest_door,
    largest_open_door,
    steady,
    wheels,
)
from app.core.modules import CORRIDOR, ModuleName
from app.core.percept import BLACK, DoorSighting, MotorCommand, Percept


@dataclass(frozen=True, slots=True)
class NavigateConfig:
    """Gains and rhythm of *navigate* (speeds: fractions of top wheel speed; steps: 64 ms)."""

    cruise_speed: float = 0.9
    """Forward speed when cruising or wandering."""
    cruise_steps: int = 40
    """Steps of driving between two scans (~230 mm at 0.9)."""
    scan_steps: int = 27
    """Steps of turning per scan (one full turn at ``scan_turn``: 0.23 rad a step)."""
    scan_turn: float = 0.95
    """Turn on the spot while scanning (+ = left)."""
    steer_gain: float = 1.0
    """Turn per radian of exit-door bearing."""
    steer_forward: float = 0.1
    """Forward speed while turning toward an exit that is off to the side."""
    centred_bearing: float = 0.25
    """|bearing| (rad) beyond which the robot turns toward the exit before driving at it."""
    approach_speed: float = 0.9
    """Forward speed toward a far exit."""
    min_approach_speed: float = 0.2
    """Forward speed as the exit's width reaches ``near_width``."""
    near_width: float = 0.7
    """Apparent width at which the robot is in front of the exit and starts passing."""
    pass_speed: float = 0.7
    """Forward speed through the door frame."""
    pass_steps: int = 60
    """Steps to keep passing after the exit last filled ``near_width``."""
    centring_gain: float = 0.0005
    """Turn per IR unit of left/right imbalance while passing."""
    wait_width: float = 0.35
    """A black exit at least this wide is near enough to wait in front of."""
    progress_width_margin: float = 0.02
    """Growth of the exit's width that counts as progress."""
    stuck_after: int = 400
    """Steps without progress before the module reports STUCK."""
    doorway_ahead_width: float = 0.45
    """Outside rooms, an open door at least this wide near the middle of the view is a
    doorway right ahead: the robot turns instead of cruising into a room that is not
    its target (the room tracker counts a door passed only when crossed head on)."""
    clear_steps: int = 15
    """Steps to keep driving out after the room tracker reports the corridor (~65 mm at
    ``pass_speed``): the tracker flips 60 mm past the door line, where a held object
    would still catch the door frame if the robot turned on the spot."""
    look_clear_level: float = 20.0
    """A doubted passage's look starts once no IR sensor reads above this (IR reads about 0
    beyond 60 mm from a surface), or ``clear_steps`` after the clearing drive at the latest;
    the same look at 10..40 measured the same (docs/BEHAVIOUR.md)."""
    lost_look_steps: int = 27
    """With the room unknown, look around this long (one scan) before acting as if in a
    room: in the corridor two door colours come into view within one turn and the
    room tracker knows it is there; if they do not, the robot is most likely in a room
    and leaves it through the only door it sees."""
    request_width: float = 0.3
    """Where doorways are reserved: in a room it knows, an exit seen at least this wide
    makes the robot ask for the room's doorway, until it has cleared the door frame."""
    back_off_width: float = 0.45
    """Waiting for the exit's doorway, an exit at least this wide is too near: back off."""
    back_off_speed: float = 0.3
    """Reverse speed of that back-off."""
    back_clear_level: float = 60.0
    """... which stops when a rear IR sensor reads this high."""


def _drive_at(door: DoorSighting, config: NavigateConfig) -> MotorCommand:
    turn = clip_unit(config.steer_gain * door.bearing)
    if abs(door.bearing) > config.centred_bearing:
        return wheels(config.steer_forward, turn)
    slowing = max(0.0, 1.0 - door.width / config.near_width)
    speed = (
        config.min_approach_speed + (config.approach_speed - config.min_approach_speed) * slowing
    )
    return wheels(speed, turn)


class NavigateModule(ConfiguredModule[NavigateConfig]):
    """*Navigate*: leave the room, move along the corridor, scan for doors."""

    name = ModuleName.NAVIGATE
    config_type = NavigateConfig

    def propose(self, percept: Percept) -> Proposal:
        proposal = super().propose(percept)
        if self._request is None:
            return proposal
        return replace(proposal, command=replace(proposal.command, door_request=self._request))

    def _definition(self, *, shared_doors: bool = False) -> NetworkDefinition:
        c = self.config
        granted: tuple[str, ...] = ("door_granted",) if shared_doors else ()

        door_behaviours = doorway_wait(
            "wait_for_exit",
            largest_open_door,
            back_off_width=c.back_off_width,
            back_clear_level=c.back_clear_level,
            back_off_speed=c.back_off_speed,
            shared_doors=shared_doors,
        )

        def exit_room(percept: Percept) -> MotorCommand:
            door = None if self._clearing else largest_open_door(percept)
            if door is None or door.width >= c.near_width:
                turn = ir_centring_turn(percept, c.centring_gain)
                if door is not None:
                    turn += 0.5 * c.steer_gain * door.bearing
                return wheels(c.pass_speed, clip_unit(turn))
            return _drive_at(door, c)

        def approach_closed(percept: Percept) -> MotorCommand:
            door = largest_door(percept, BLACK)
            return MotorCommand.stop() if door is None else _drive_at(door, c)

        def wait(_: Percept) -> MotorCommand:
            return MotorCommand.stop()

        turn = steady(0.0, c.scan_turn)
        drive = steady(c.cruise_speed, 0.0)

        return NetworkDefinition(
            name=ModuleName.NAVIGATE,
            propositions=(
                "in_corridor",
                "in_room",
                "outside_rooms",
                "exit_door_seen",
                "exit_door_unseen",
                "exit_closed",
                "closed_exit_near",
                "closed_exit_far",
                "door_in_view",
                "scanning",
                "cruising",
                *(("door_granted", "door_not_granted") if shared_doors else ()),
            ),
            goals=("in_corridor",),
            behaviours=(
                Behaviour(
                    "exit_room",
                    ("in_room", "exit_door_seen", *granted),
                    ("in_corridor",),
                    ("in_room",),
                    exit_room,
                ),
                Behaviour(
                    "approach_closed_exit",
                    ("in_room", "exit_closed", "closed_exit_far"),
                    ("closed_exit_near",),
                    ("closed_exit_far",),
                    approach_closed,
                ),
                Behaviour(
                    "wait_at_closed_exit",
                    ("in_room", "exit_closed", "closed_exit_near"),
                    ("exit_door_seen",),
                    ("exit_closed",),
                    wait,
                    role=BehaviourRole.WAIT,
                ),
                Behaviour(
                    "look_for_exit",
                    ("in_room", "exit_door_unseen", "scanning"),
                    ("exit_door_seen",),
                    ("exit_door_unseen",),
                    turn,
                ),
                Behaviour(
                    "wander_room",
                    ("in_room", "exit_door_unseen", "cruising"),
                    ("exit_door_seen",),
                    ("exit_door_unseen",),
                    drive,
                ),
                Behaviour(
                    "scan_corridor", ("outside_rooms", "scanning"), ("door_in_view",), (), turn
                ),
                Behaviour(
                    "cruise_corridor", ("outside_rooms", "cruising"), ("door_in_view",), (), drive
                ),
                *door_behaviours,
            ),
            description="leave rooms, follow the corridor and scan for doors",
        )

    def _forget(self) -> None:
        self._t = 0
        self._last_near_step: int | None = None
        self._best_width = 0.0
        self._last_room: str | None = None
        self._seen_any_room = False
        self._colours_seen: set[str] = set()
        self._lost_steps = 0
        self._phase_origin = 0
        self._exit_filled_view = False
        self._crossed_step: int | None = None
        self._clear_until: int | None = None
        self._clearing = False
        self._was_in_room = False
        self._request: str | None = None
        self._exit_room: str | None = None
        self._belief: str | None = None
        self._left_room: str | None = None
        self._left_step = 0
        self._doubt_room: str | None = None
        self._doubt_start: int | None = None

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        self._t += 1
        room = percept.believed_room
        self._lost_steps = self._lost_steps + 1 if room is None else 0
        open_door = largest_open_door(percept)
        if room is None and self._exit_filled_view and open_door is None:
            # The exit filled the view, centred, and is gone at once: the camera has
            # crossed the doorway's line.
            self._crossed_step = self._t
        elif room is not None or (open_door is not None and open_door.width >= c.near_width):
            self._crossed_step = None
        if self._crossed_step is not None and self._t - self._crossed_step >= c.clear_steps:
            # Out through the exit with the room still unknown: most likely in the
            # corridor now, so look around afresh as outside rooms instead of taking
            # the door just passed for the exit again.
            self._crossed_step = None
            self._lost_steps = 0
            self._last_near_step = None
            self._phase_origin = self._t - 1
        lost_in_room = room is None and self._lost_steps > c.lost_look_steps
        doubting = percept.door_granted is None and self._doubt(room)
        in_room = ((room is not None and room != CORRIDOR) or lost_in_room) and not doubting
        if in_room:
            if self._doubt_room is None:
                self._clear_until = None
        elif self._was_in_room and self._last_near_step is not None:
            # Just came out through the exit: finish clearing the door frame first.
            self._clear_until = self._t + c.clear_steps
        self._was_in_room = in_room
        clearing = self._clear_until is not None and self._t <= self._clear_until
        if (
            self._doubt_room is not None
            and self._doubt_start is None
            and self._clear_until is not None
            and self._clear_until < self._t <= self._clear_until + c.clear_steps
            and max(percept.ir) > c.look_clear_level
        ):
            # Still beside the door frame (or another robot): the look's turn on the spot
            # would swing into it, and avoid obstacles would turn it back, step after
            # step.  Drive on clear of it first, for at most another clear_steps.
            clearing = True
        if self._doubt_room is not None and not clearing and self._doubt_start is None:
            # Clear of the door frame: look around (scan first) where the robot is.
            self._doubt_start = self._t
            self._phase_origin = self._t - 1
            in_room = False
        self._clearing = clearing
        in_room = in_room or clearing
        # While clearing, the doors in view are the corridor's, not the exit.
        exit_door = largest_open_door(percept) if in_room and not clearing else None
        if exit_door is not None and exit_door.width >= c.near_width:
            self._last_near_step = self._t
        self._exit_filled_view = (
            exit_door is not None
            and exit_door.width >= c.near_width
            and abs(exit_door.bearing) <= c.centred_bearing
        )
        if not in_room:
            self._last_near_step = None
        passing = (
            self._last_near_step is not None and self._t - self._last_near_step <= c.pass_steps
        )
        exit_seen = in_room and (exit_door is not None or passing or clearing)
        black = largest_door(percept, BLACK)
        closed = in_room and not exit_seen and black is not None
        closed_near = closed and black is not None and black.width >= c.wait_width
        # Look around first: a fresh start (a module just begun, a robot just put
        # down) scans before it drives, so a door already in sight is found at once.
        phase = (self._t - 1 - self._phase_origin) % (c.cruise_steps + c.scan_steps)
        scanning = phase < c.scan_steps or (self._doubt_start is not None and not in_room)
        if not in_room:
            ahead = largest_open_door(percept)
            if (
                ahead is not None
                and ahead.width >= c.doorway_ahead_width
                and abs(ahead.bearing) <= c.centred_bearing
            ):
                scanning = True
        doors: dict[str, bool] = {}
        if percept.door_granted is not None:
            if "door_granted" not in self.definition.propositions:
                self._rebuild(self._definition(shared_doors=True))
            if room is not None and room != CORRIDOR:
                self._exit_room = room
            elif not clearing:
                self._exit_room = None
            waiting = self._request is not None and not percept.door_granted
            wants = (
                (exit_door is not None and exit_door.width >= c.request_width)
                or passing
                or clearing
            )
            self._request = (
                self._exit_room if self._exit_room is not None and (wants or waiting) else None
            )
            blocked = self._request is not None and waiting
            doors = {"door_granted": not blocked, "door_not_granted": blocked}
        return {
            **doors,
            "in_corridor": room == CORRIDOR and not clearing,
            "in_room": in_room,
            "outside_rooms": not in_room,
            "exit_door_seen": exit_seen,
            "exit_door_unseen": in_room and not exit_seen and not closed,
            "exit_closed": closed,
            "closed_exit_near": closed_near,
            "closed_exit_far": closed and not closed_near,
            "door_in_view": bool(percept.doors),
            "scanning": scanning,
            "cruising": not scanning,
        }

    def _doubt(self, room: str | None) -> bool:
        """Whether the belief ``room`` is a doubtful passage back into the room just left.

        Leaving room R the tracker may report the corridor and, a few steps on, a passage
        back into R although the robot drove on out (it saw another door through the
        doorway on the way out, and counted the exit's vanishing as a passage from the
        corridor).  Believing R, the robot would keep "passing" an exit that is behind
        it and drive across the corridor into the far wall.  So a return to R within
        ``pass_steps`` of leaving it is doubted: the robot finishes clearing the door
        frame, then looks around on the spot for one scan (in the corridor two door
        colours come into view and the tracker corrects itself); still believing R
        after the scan, it acts as in R.  Returns ``True`` while the robot should act
        as outside rooms for that look.
        """
        c = self.config
        previous, self._belief = self._belief, room
        if previous is not None and previous != CORRIDOR and room == CORRIDOR:
            self._left_room, self._left_step = previous, self._t
        elif (
            room is not None
            and room == self._left_room
            and previous == CORRIDOR
            and self._t - self._left_step <= c.pass_steps
        ):
            self._doubt_room, self._doubt_start = room, None
        if self._doubt_room is None:
            return False
        if room != self._doubt_room or (
            self._doubt_start is not None and self._t - self._doubt_start >= c.lost_look_steps
        ):
            self._doubt_room = self._doubt_start = None
            return False
        return self._doubt_start is not None

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        progressed = False
        if not self._seen_any_room or percept.believed_room != self._last_room:
            self._seen_any_room = True
            self._last_room = percept.believed_room
            self._best_width = 0.0  # a new room has a new exit to approach
            progressed = True
        colours = {d.colour for d in percept.doors if d.colour != BLACK}
        if not colours <= self._colours_seen:
            self._colours_seen |= colours
            progressed = True
        exit_door = largest_open_door(percept)
        margin = self.config.progress_width_margin
        if (
            state["in_room"]
            and exit_door is not None
            and exit_door.width > self._best_width + margin
        ):
            self._best_width = exit_door.width
            progressed = True
        return progressed
