"""The *find objects* module (specific) and its drop-off mode, *release object*.

*find_object* — goal ``holding_object``.  The object sits under a light, so:

* ``search_by_turning`` / ``search_by_wandering``: no light sensed → light sensed.  The
  search alternates ``search_turn_steps`` steps of turning on the spot with
  ``search_wander_steps`` steps of driving forward, so it both looks around and moves;
* ``face_light``: light sensed but not straight ahead → ahead.  Turns toward the
  brighter side of the eight light sensors (with the light behind, one way round);
* ``approach_light``: light ahead → object in reach.  Drives at it, steering on the
  front-left/front-right difference and slowing down as the light grows;
* ``grip_object``: object in reach → holding.  Stops and grips.

*release_object* — goal ``object_released`` (true once nothing is held):

* ``move_clear_of_door``: holding, not settled → settled.  Drives on into the room,
  bending toward the room's lamp, until it is at the room's drop point: at least
  ``settle_steps`` steps (clear of the door frame), then until the brightest light
  reading reaches ``drop_light`` (under the lamp, where the room's parcels are kept and
  where the next pick-up in this room starts), something is in reach, or
  ``max_settle_steps`` have passed;
* ``put_down_object``: holding and settled → released.  Stops and opens the gripper.

Where the office reserves doorways (a fleet: :attr:`~app.core.percept.Percept.door_granted`
is not ``None`` on its first percept), *release object* remembers the room it started in
(the drop room, the one the robot believes it is in).  Pushed or turned back out of it
before the parcel is down — another robot in the doorway, avoid obstacles turning it
away — it puts nothing down outside: while holding and believing another place (the
corridor), it drives back in the way *go to a room* does (an inner go-to-room for the drop
room, whose doorway request and wait carry over), then settles afresh.  A solo robot's
module is exactly the one above.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, BehaviourRole, NetworkDefinition
from app.behaviour.go_to_room import DEFAULT_DOOR_COLOURS, GoToRoomModule
from app.behaviour.module import BehaviourModule, Proposal
from app.behaviour.sensing import FRONT, clip_unit, wheels
from app.core.modules import CORRIDOR, ModuleName
from app.core.percept import IR_MAX, GripperAction, MotorCommand, Percept

LIGHT_LEFT = (0, 1, 2, 7)
"""Light sensors on the robot's left half (left, 45° left, front-left, back-left)."""
LIGHT_RIGHT = (3, 4, 5, 6)
"""Light sensors on the robot's right half (front-right, 45° right, right, back-right)."""
LIGHT_BACK_RIGHT = 6
LIGHT_BACK_LEFT = 7
LIGHT_BACK = (LIGHT_BACK_RIGHT, LIGHT_BACK_LEFT)
"""The two light sensors facing backwards."""


@dataclass(frozen=True, slots=True)
class FindObjectConfig:
    """Gains and thresholds of *find objects*.  Light readings are 0..1023 (brighter = higher)."""

    light_detect: float = 40.0
    """The brightest reading must reach this for the light to count as sensed."""
    ahead_ratio: float = 0.8
    """The light is ahead when the brighter front sensor is at least this share of the brightest."""
    balance_tolerance: float = 0.2
    """...and |front-left - front-right| / (front-left + front-right) is at most this."""
    face_turn: float = 0.4
    """Turn on the spot toward the light (fraction of top wheel speed)."""
    approach_speed: float = 0.9
    """Forward speed toward a faint (far) light."""
    min_approach_speed: float = 0.3
    """Forward speed as the front light reading nears 1023."""
    approach_gain: float = 0.5
    """Turn per unit of front imbalance while approaching."""
    search_turn: float = 0.5
    """Turn on the spot while searching."""
    search_forward: float = 0.5
    """Forward speed while wandering in search."""
    search_turn_steps: int = 45
    """Search steps spent turning (about one full turn at ``search_turn``)."""
    search_wander_steps: int = 30
    """Search steps spent driving forward between turns."""
    progress_light_margin: float = 10.0
    """A rise of the brightest reading above its best so far that counts as progress."""
    stuck_after: int = 400
    """Steps without progress before the module reports STUCK."""


@dataclass(frozen=True, slots=True)
class ReleaseObjectConfig:
    """Parameters of *release object*."""

    settle_steps: int = 15
    """Steps to drive on into the room at least (0: may release at once): at
    ``settle_speed`` about 75 mm, so the parcel lies clear of the doorway."""
    drop_light: float = 700.0
    """After ``settle_steps``, release once the brightest light reading reaches this
    (0..1023): near the room's lamp, the drop point."""
    max_settle_steps: int = 120
    """Release after this many steps even if the lamp was not reached."""
    settle_speed: float = 0.8
    """Forward speed while settling."""
    settle_light_gain: float = 0.4
    """Turn per unit of left/right light imbalance while settling: toward the room's
    lamp, into the middle of the room rather than along a wall."""
    stuck_after: int = 60
    """Steps without progress (still holding after settling) before STUCK."""


def light_sides(percept: Percept) -> tuple[float, float]:
    """Total light on the left half and on the right half."""
    return (
        sum(percept.light[i] for i in LIGHT_LEFT),
        sum(percept.light[i] for i in LIGHT_RIGHT),
    )


class FindObjectModule(BehaviourModule):
    """*Find objects*: search the room, follow the light, grip the object."""

    name = ModuleName.FIND_OBJECT
    _face_left: bool
    _light_behind: bool

    def __init__(
        self,
        *,
        config: FindObjectConfig | None = None,
        engine_config: EngineConfig | None = None,
    ) -> None:
        self.config = config if config is not None else FindObjectConfig()
        self._forget()
        super().__init__(
            self._definition(), engine_config=engine_config, stuck_after=self.config.stuck_after
        )

    def _definition(self) -> NetworkDefinition:
        c = self.config

        def turn_search(_: Percept) -> MotorCommand:
            return wheels(0.0, c.search_turn)

        def wander_search(_: Percept) -> MotorCommand:
            return wheels(c.search_forward, 0.0)

        def face(percept: Percept) -> MotorCommand:
            light = percept.light
            brightest = max(range(len(light)), key=lambda i: light[i])
            if brightest in LIGHT_BACK:
                # The light is behind: pick a way round once and keep it until the light
                # is in front of a side sensor (turning back and forth on two noisy back
                # readings would never bring it round).
                if not self._light_behind:
                    self._face_left = light[LIGHT_BACK_LEFT] >= light[LIGHT_BACK_RIGHT]
                self._light_behind = True
            else:
                self._light_behind = False
                left, right = light_sides(percept)
                self._face_left = left >= right
            return wheels(0.0, c.face_turn if self._face_left else -c.face_turn)

        def approach(percept: Percept) -> MotorCommand:
            front_left, front_right = (percept.light[i] for i in FRONT)
            total = front_left + front_right
            imbalance = (front_left - front_right) / total if total > 0 else 0.0
            brightness = max(front_left, front_right) / IR_MAX
            speed = c.min_approach_speed + (c.approach_speed - c.min_approach_speed) * max(
                0.0, 1.0 - brightness
            )
            return wheels(speed, clip_unit(c.approach_gain * imbalance))

        def grip(_: Percept) -> MotorCommand:
            return MotorCommand(0.0, 0.0, GripperAction.GRIP)

        return NetworkDefinition(
            name=ModuleName.FIND_OBJECT,
            propositions=(
                "holding_object",
                "hands_free",
                "object_in_reach",
                "object_out_of_reach",
                "light_sensed",
                "light_unsensed",
                "light_ahead",
                "light_off_axis",
                "search_turning",
                "search_wandering",
            ),
            goals=("holding_object",),
            behaviours=(
                Behaviour(
                    "search_by_turning",
                    ("hands_free", "object_out_of_reach", "light_unsensed", "search_turning"),
                    ("light_sensed",),
                    ("light_unsensed",),
                    turn_search,
                ),
                Behaviour(
                    "search_by_wandering",
                    ("hands_free", "object_out_of_reach", "light_unsensed", "search_wandering"),
                    ("light_sensed",),
                    ("light_unsensed",),
                    wander_search,
                ),
                Behaviour(
                    "face_light",
                    ("hands_free", "object_out_of_reach", "light_off_axis"),
                    ("light_ahead",),
                    ("light_off_axis",),
                    face,
                ),
                Behaviour(
                    "approach_light",
                    ("hands_free", "object_out_of_reach", "light_ahead"),
                    ("object_in_reach",),
                    ("object_out_of_reach",),
                    approach,
                ),
                Behaviour(
                    "grip_object",
                    ("hands_free", "object_in_reach"),
                    ("holding_object",),
                    ("hands_free",),
                    grip,
                ),
            ),
            description="find the object under the light and grip it",
        )

    def _forget(self) -> None:
        self._t = 0
        self._face_left = True
        self._light_behind = False
        self._best_light = -1.0
        self._last_in_reach: bool | None = None

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        self._t += 1
        brightest = max(percept.light)
        sensed = brightest >= c.light_detect
        front = max(percept.light[i] for i in FRONT)
        front_left, front_right = (percept.light[i] for i in FRONT)
        total = front_left + front_right
        balanced = total > 0 and abs(front_left - front_right) / total <= c.balance_tolerance
        ahead = sensed and front >= c.ahead_ratio * brightest and balanced
        phase = (self._t - 1) % (c.search_turn_steps + c.search_wander_steps)
        return {
            "holding_object": percept.holding,
            "hands_free": not percept.holding,
            "object_in_reach": percept.object_in_reach,
            "object_out_of_reach": not percept.object_in_reach,
            "light_sensed": sensed,
            "light_unsensed": not sensed,
            "light_ahead": ahead,
            "light_off_axis": sensed and not ahead,
            "search_turning": phase < c.search_turn_steps,
            "search_wandering": phase >= c.search_turn_steps,
        }

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        progressed = False
        brightest = max(percept.light)
        if self._best_light < 0 or brightest > self._best_light + self.config.progress_light_margin:
            self._best_light = max(brightest, self._best_light)
            progressed = True
        if percept.object_in_reach != self._last_in_reach:
            self._last_in_reach = percept.object_in_reach
            progressed = True
        return progressed


class ReleaseObjectModule(BehaviourModule):
    """*Release object*: drive clear of the door, then put the held object down."""

    name = ModuleName.RELEASE_OBJECT

    def __init__(
        self,
        *,
        door_colours: Mapping[str, str] | None = None,
        config: ReleaseObjectConfig | None = None,
        engine_config: EngineConfig | None = None,
    ) -> None:
        self.config = config if config is not None else ReleaseObjectConfig()
        self.door_colours = dict(DEFAULT_DOOR_COLOURS if door_colours is None else door_colours)
        self._engine_config = engine_config
        self._forget()
        super().__init__(
            self._definition(), engine_config=engine_config, stuck_after=self.config.stuck_after
        )

    def _definition(self) -> NetworkDefinition:
        c = self.config

        def settle(percept: Percept) -> MotorCommand:
            left, right = light_sides(percept)
            total = left + right
            imbalance = (left - right) / total if total > 0 else 0.0
            return wheels(c.settle_speed, clip_unit(c.settle_light_gain * imbalance))

        def release(_: Percept) -> MotorCommand:
            return MotorCommand(0.0, 0.0, GripperAction.RELEASE)

        return NetworkDefinition(
            name=ModuleName.RELEASE_OBJECT,
            propositions=("object_released", "holding_object", "settled", "unsettled"),
            goals=("object_released",),
            behaviours=(
                Behaviour(
                    "move_clear_of_door",
                    ("holding_object", "unsettled"),
                    ("settled",),
                    ("unsettled",),
                    settle,
                ),
                Behaviour(
                    "put_down_object",
                    ("holding_object", "settled"),
                    ("object_released",),
                    ("holding_object",),
                    release,
                ),
            ),
            description="put the held object down clear of the door",
        )

    def _forget(self) -> None:
        self._t = 0
        self._settled = False
        self._started = False
        self._drop_room: str | None = None
        self._return: GoToRoomModule | None = None

    @property
    def returning(self) -> bool:
        """Whether the robot is driving back into the drop room (see the module docstring)."""
        return self._return is not None

    def propose(self, percept: Percept) -> Proposal:
        room = percept.believed_room
        if not self._started:
            self._started = True
            if (
                percept.door_granted is not None
                and room is not None
                and room != CORRIDOR
                and room in self.door_colours
            ):
                self._drop_room = room
        drop = self._drop_room
        if drop is None or not percept.holding or room is None or room == drop:
            self._return = None
            return super().propose(percept)
        if self._return is None:
            colour = self.door_colours[drop]
            self._return = GoToRoomModule(
                drop,
                colour,
                other_colours=[c for c in self.door_colours.values() if c != colour],
                engine_config=self._engine_config,
            )
        inner = self._return
        back = inner.propose(percept)
        inner.conclude(back, blocked=back.role is BehaviourRole.WAIT)
        # Back in, it settles afresh (clear of the door, toward the lamp).
        self._t = 0
        self._settled = False
        # The way back makes progress until the inner go-to-room would report STUCK.
        return replace(
            back,
            module=self.name,
            goal_reached=False,
            progressed=inner.steps_without_progress < inner.stuck_after,
        )

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        self._t += 1
        self._settled = self._settled or (
            self._t > c.settle_steps
            and (
                max(percept.light) >= c.drop_light
                or percept.object_in_reach
                or self._t > c.max_settle_steps
            )
        )
        settled = self._settled
        return {
            "object_released": not percept.holding,
            "holding_object": percept.holding,
            "settled": settled,
            "unsettled": not settled,
        }

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        # Driving in to settle is progress; once settled, only letting go is.
        return not state["settled"] or not percept.holding
