"""The *avoid obstacles* module (common): keep clear of walls using the IR sensors.

Goal ``clear_of_obstacles`` — no front or side IR sensor above its threshold.  IR is
about 0 beyond 60 mm from a surface and near 1000 at contact, so the default side
threshold (400) trips at roughly 35 mm and the front one (300) a little earlier.

Behaviours (preconditions → add list ``clear_of_obstacles`` for all three):

* ``veer_right``: obstacle on the left (not dead ahead) → keeps moving, turning right;
* ``veer_left``: obstacle on the right (not dead ahead) → keeps moving, turning left;
* ``turn_away``: obstacle ahead → turns on the spot away from the nearer side.

The turn grows with how far the reading is past the threshold.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from app.behaviour.config import EngineConfig
from app.behaviour.definition import Behaviour, NetworkDefinition
from app.behaviour.module import BehaviourModule
from app.behaviour.sensing import FRONT, LEFT_SIDE, RIGHT_SIDE, side_levels, wheels
from app.core.modules import ModuleName
from app.core.percept import IR_MAX, MotorCommand, Percept


@dataclass(frozen=True, slots=True)
class AvoidObstaclesConfig:
    """Thresholds (IR units, 0..1023) and gains (fractions of top wheel speed)."""

    side_threshold: float = 400.0
    """A left/right-half sensor above this means an obstacle on that side."""
    front_threshold: float = 300.0
    """Either front sensor above this means an obstacle ahead."""
    veer_forward: float = 0.3
    """Forward speed while veering away (reduced as the obstacle gets closer)."""
    veer_min_turn: float = 0.2
    """Turn just past the threshold."""
    veer_gain: float = 0.5
    """Extra turn at contact (scaled by how far past the threshold the reading is)."""
    rotate_speed: float = 0.5
    """Turn on the spot when the way ahead is blocked."""
    yield_to_gripper: bool = False
    """Report clear while an object is in the gripper's reach (the gripper's own sensor):
    what the IR sees then is the object to pick up, not an obstacle."""
    progress_margin: float = 20.0
    """A drop of the highest IR reading that counts as progress."""
    stuck_after: int = 150
    """Steps without progress before the module reports STUCK."""


class AvoidObstaclesModule(BehaviourModule):
    """*Avoid obstacles*: turn away from the side with the higher IR readings."""

    name = ModuleName.AVOID_OBSTACLES

    def __init__(
        self,
        *,
        config: AvoidObstaclesConfig | None = None,
        engine_config: EngineConfig | None = None,
    ) -> None:
        self.config = config if config is not None else AvoidObstaclesConfig()
        self._forget()
        super().__init__(
            self._definition(), engine_config=engine_config, stuck_after=self.config.stuck_after
        )

    def _definition(self) -> NetworkDefinition:
        c = self.config

        def veer(percept: Percept) -> MotorCommand:
            left, right = side_levels(percept.ir)
            closeness = min(
                1.0, max(0.0, (max(left, right) - c.side_threshold) / (IR_MAX - c.side_threshold))
            )
            turn = c.veer_min_turn + c.veer_gain * closeness
            # Away from the nearer side: obstacle left -> turn right (negative).
            return wheels(c.veer_forward * (1.0 - closeness), -turn if left >= right else turn)

        def turn_away(percept: Percept) -> MotorCommand:
            left, right = side_levels(percept.ir)
            return wheels(0.0, -c.rotate_speed if left >= right else c.rotate_speed)

        return NetworkDefinition(
            name=ModuleName.AVOID_OBSTACLES,
            propositions=(
                "clear_of_obstacles",
                "obstacle_ahead",
                "obstacle_left",
                "obstacle_right",
            ),
            goals=("clear_of_obstacles",),
            behaviours=(
                Behaviour("veer_right", ("obstacle_left",), ("clear_of_obstacles",), (), veer),
                Behaviour("veer_left", ("obstacle_right",), ("clear_of_obstacles",), (), veer),
                Behaviour("turn_away", ("obstacle_ahead",), ("clear_of_obstacles",), (), turn_away),
            ),
            description="keep clear of walls and obstacles",
        )

    def _forget(self) -> None:
        self._lowest_peak: float | None = None

    def _observe(self, percept: Percept) -> Mapping[str, bool]:
        c = self.config
        ir = percept.ir
        if c.yield_to_gripper and percept.object_in_reach and not percept.holding:
            return {
                "clear_of_obstacles": True,
                "obstacle_ahead": False,
                "obstacle_left": False,
                "obstacle_right": False,
            }
        ahead = max(ir[i] for i in FRONT) > c.front_threshold
        left = max(ir[i] for i in LEFT_SIDE)
        right = max(ir[i] for i in RIGHT_SIDE)
        on_left = not ahead and left > c.side_threshold and left >= right
        on_right = not ahead and right > c.side_threshold and right > left
        return {
            "clear_of_obstacles": not (ahead or on_left or on_right),
            "obstacle_ahead": ahead,
            "obstacle_left": on_left,
            "obstacle_right": on_right,
        }

    def _progressed(self, percept: Percept, state: Mapping[str, bool]) -> bool:
        peak = max(percept.ir[i] for i in LEFT_SIDE + RIGHT_SIDE)
        if self._lowest_peak is None or peak < self._lowest_peak - self.config.progress_margin:
            self._lowest_peak = peak
            return True
        return False
