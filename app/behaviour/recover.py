"""The *recover* module (common): look for a way out before a module reports STUCK.

A robot can be held where its sensors do not tell it so: pressed against a door post's
end that no IR beam meets, wedged against another robot, turned into a corner.  The
specific module then makes no progress; before its ``stuck_after`` steps run out, this
module backs off, turns toward the freer side and lets the specific module try again.

It watches the specific module's own memory — the number of steps it has gone without
progress — never ground truth.  Goal ``moving_freely``: not in a recovery.

Behaviours (preconditions → add list):

* ``back_off``: stalled → backed off.  Reverses straight back, for ``back_off_mm`` of
  odometry (or until a rear IR sensor meets something, or ``back_off_max_steps``);
* ``turn_aside``: stalled and backed off → turned aside (deletes stalled).  Turns on the
  spot toward the side with the lower IR readings (alternating sides by attempt when
  they are level) through ``turn_angle`` of odometry heading; then the recovery ends
  and the specific module's own behaviours act again.

A recovery starts when the watched module has gone ``start_fractions[k]`` of its
``stuck_after`` steps without progress (the k-th recovery of one run of the module), so
a module still reports STUCK once its whole limit passes without progress.  The
controller gives this module's choice the wheels before avoid_obstacles' (it is a
safety helper whose behaviours are only executable in a recovery).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, NetworkDefinition
from app.behaviour.module import BehaviourModule
from app.behaviour.sensing import LEFT_SIDE, RIGHT_SIDE, wheels
from app.core.modules import ModuleName
from app.core.percept import MotorCommand, Percept

REAR = (6, 7)
"""The two sensors that look backwards (back-right, back-left)."""


@dataclass(frozen=True, slots=True)
class RecoverConfig:
    """When a recovery starts and how far it backs off and turns (mm, radians, steps)."""

    start_fractions: tuple[float, ...] = (0.5, 0.75)
    """A recovery starts when the watched module's steps without progress reach each of
    these fractions of its ``stuck_after``; one recovery per fraction and module run."""
    back_off_speed: float = 0.5
    """Reverse speed (fraction of top wheel speed)."""
    back_off_mm: float = 60.0
    """Odometry travel backwards that ends the back-off."""
    back_off_max_steps: int = 40
    """A back-off ends after this many steps whatever the odometry says."""
    rear_threshold: float = 300.0
    """A rear IR reading above this ends the back-off (something behind)."""
    turn_speed: float = 0.5
    """Turn on the spot (fraction of top wheel speed)."""
    turn_angle: float = 1.0
    """Odometry heading change (rad, ~57°) that ends the turn."""
    turn_max_steps: int = 40
    """A turn ends after this many steps whatever the odometry says."""


class RecoverModule(BehaviourModule):
    """*Recover* for the module ``watch`` (see the module docstring).

    Without ``watch`` it has nothing to watch: never stalled, its goal always holds.
    """

    name = ModuleName.RECOVER

    def __init__(
        self,
        watch: BehaviourModule | None = None,
        *,
        config: RecoverConfig | None = None,
        engine_config: EngineConfig | None = None,
    ) -> None:
        self.watch = watch
        self.config = config if config is not None else RecoverConfig()
        if any(not 0.0 < f < 1.0 for f in self.config.start_fractions):
            raise ValueError("recover: start_fractions must lie strictly between 0 and 1")
        self._forget()
        stuck_after = watch.stuck_after if watch is not None else 1
        super().__init__(self._definition(), engine_config=engine_config, stuck_after=stuck_after)

    def _definition(self) -> NetworkDefinition:
        c = self.config

        def back_off(_: Percept) -> MotorCommand:
            return wheels(-c.back_off_speed, 0.0)

        def turn_aside(_: Percept) -> MotorCommand:
            return wheels(0.0, self._turn_side * c.turn_speed)

        return NetworkDefinition(
            name=ModuleName.RECOVER,
            propositions=("moving_freely", "stalled", "backed_off", "turned_aside"),
            goals=("moving_freely",),
            behaviours=(
                Behaviour("back_off", ("stalled",), ("backed_off",), (), back_off),
                Behaviour(
                    "turn_aside",
                    ("stalled", "backed_off"),
                    ("turned_aside", "moving_freely"),
                    ("stalled",),
                    turn_aside,
                ),
            ),
            description="back off and turn aside when the module makes no progress",
        )

    def _forget(self) -> None:
        self._attempts = 0
        self._phase = ""  # "", "back", "turn"
        self._phase_steps = 0
        self._origin = (0.0, 0.0, 0.0)
        self._turn_side = 1.0
        self._last_count = 0

    def _start_phase(self, phase: str, percept: Percept) -> None:
        self._phase = phase
        self._phase_steps = 0
        self._origin = percept.odometry

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        watch = self.watch
        count = watch.steps_without_progress if watch is not None else 0
        if count < self._last_count:
            # The watched module made progress: any recovery is over, and a later stall
            # gets its recoveries afresh.
            self._phase = ""
            self._attempts = 0
        self._last_count = count
        if (
            not self._phase
            and watch is not None
            and self._attempts < len(c.start_fractions)
            and count >= c.start_fractions[self._attempts] * watch.stuck_after
        ):
            self._attempts += 1
            self._start_phase("back", percept)
        x0, y0, h0 = self._origin
        x, y, heading = percept.odometry
        if self._phase == "back":
            self._phase_steps += 1
            behind = max(percept.ir[i] for i in REAR) > c.rear_threshold
            if (
                math.hypot(x - x0, y - y0) >= c.back_off_mm
                or behind
                or self._phase_steps > c.back_off_max_steps
            ):
                left = sum(percept.ir[i] for i in LEFT_SIDE)
                right = sum(percept.ir[i] for i in RIGHT_SIDE)
                if left == right:
                    self._turn_side = 1.0 if self._attempts % 2 else -1.0
                else:
                    self._turn_side = 1.0 if left < right else -1.0
                self._start_phase("turn", percept)
        elif self._phase == "turn":
            self._phase_steps += 1
            turned = abs((heading - h0 + math.pi) % (2.0 * math.pi) - math.pi)
            if turned >= c.turn_angle or self._phase_steps > c.turn_max_steps:
                self._phase = ""
        return {
            "moving_freely": not self._phase,
            "stalled": bool(self._phase),
            "backed_off": self._phase == "turn",
            "turned_aside": not self._phase,
        }

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        return True  # its own stuck count never matters: the watched module's does
