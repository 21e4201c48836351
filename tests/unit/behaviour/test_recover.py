"""Stuck recovery: back off, turn aside, try again — chosen by the networks, before STUCK."""

from __future__ import annotations

import math

from app.behaviour import ModuleStatus
from app.behaviour.recover import RecoverModule
from app.behaviour.registry import create_controller
from app.core.percept import MotorCommand, Percept

from .percepts import QUIET, door

TOP_SPEED_MM_S = 100.0
STEP_S = 0.064
WHEEL_BASE_MM = 53.0


class Odometer:
    """Integrates the commands the robot was given, as the robot's own tracker does."""

    def __init__(self) -> None:
        self.x = self.y = self.heading = 0.0

    def advance(self, command: MotorCommand) -> None:
        v = (command.left + command.right) / 2.0 * TOP_SPEED_MM_S
        w = (command.right - command.left) * TOP_SPEED_MM_S / WHEEL_BASE_MM
        self.heading += w * STEP_S
        self.x += v * STEP_S * math.cos(self.heading)
        self.y += v * STEP_S * math.sin(self.heading)

    def percept(self) -> Percept:
        # A robot held in front of a door it never reaches: the same small red door,
        # no progress, quiet IR (a post's end no beam meets).
        return Percept(
            ir=QUIET,
            light=QUIET,
            doors=(door("red", 0.0, 0.3),),
            believed_room="corridor",
            odometry=(self.x, self.y, self.heading),
        )


def test_a_module_without_progress_backs_off_and_turns_before_it_reports_stuck() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    assert [m.name for m in controller.safety] == ["recover", "avoid_obstacles"]
    odo = Odometer()
    acted: list[tuple[int, str, str | None]] = []
    statuses = []
    for t in range(410):
        step = controller.step(odo.percept())
        odo.advance(step.command)
        acted.append((t, step.module, step.behaviour))
        statuses.append(step.status)
    recovering = [(t, b) for t, m, b in acted if m == "recover"]
    # Two recoveries, at half and at three quarters of go_to_room's 400-step limit.
    starts = [t for t, b in recovering if b == "back_off" and (t - 1, "back_off") not in recovering]
    assert len(starts) == 2 and 195 <= starts[0] <= 205 and 295 <= starts[1] <= 305
    # Each backs off first (wheels reversed), then turns on the spot, then go_to_room
    # acts again (try again).
    for start in starts:
        episode = [b for t, b in recovering if start <= t < start + 90]
        assert episode[0] == "back_off" and "turn_aside" in episode
        assert episode.index("turn_aside") > 5
    back = next(s for s in acted if s[2] == "back_off")
    assert back[1] == "recover"
    assert acted[starts[0] + 80][1] == "go_to_room"
    # The module still reports STUCK once its whole limit passes without progress.
    first_stuck = statuses.index(ModuleStatus.STUCK)
    assert 399 <= first_stuck <= 402


def test_the_back_off_reverses_and_the_turn_goes_to_the_freer_side() -> None:
    controller = create_controller("go_to_room", room="room1", colour="red")
    odo = Odometer()
    commands = []
    for _ in range(260):
        step = controller.step(odo.percept())
        odo.advance(step.command)
        if step.module == "recover":
            commands.append((step.behaviour, step.command))
    back = [c for b, c in commands if b == "back_off"]
    turn = [c for b, c in commands if b == "turn_aside"]
    assert back and all(c.left < 0 and c.right < 0 for c in back)
    assert turn and all(c.left == -c.right != 0 for c in turn)


def test_a_recover_module_alone_is_never_stalled() -> None:
    alone = RecoverModule()
    step = alone.step(Percept(ir=QUIET, light=QUIET))
    assert step.status is ModuleStatus.SUCCEEDED
