"""The reactive baseline of Fig. 12: rules from the sensors only, no planner, no waiting.

The baseline runs the same modules in the same order as a delivery (navigate, go to
the departure room, find the object, navigate, go to the destination, release), but
nothing above them: no queue, no check events, no memory kept across attempts.  Where
the hybrid robot's module selects a WAIT behaviour in front of a black door, the
baseline does what a purely reactive robot does: it may drive up to the black door, but
where the hybrid robot would stand still it backs off, turns round, and starts the
module afresh (its memory of door colours gone), so it retries when the rules lead it
back.  Each such turn-back is a futile attempt.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from app.behaviour import ModuleStatus, create_controller
from app.core.percept import MotorCommand
from app.experiments.runner import DoorEvent
from app.robot.driver import delivery_calls
from app.robot.sim import Pose, Simulator
from app.robot.world import World

BACK_OFF_STEPS = 8
"""Steps of reversing away from a black door (about 40 mm)."""
TURN_STEPS = 13
"""Steps of spinning on the spot after backing off (about 180°)."""


@dataclass
class ReactiveRun:
    """How the baseline did: steps to completion, turn-backs, and the simulator."""

    sim: Simulator
    steps: int
    completed: bool
    turn_backs: int
    modules: list[tuple[int, str, str | None]] = field(default_factory=list)
    """(step, module, behaviour) whenever the acting pair changed (for a timeline)."""


def run_reactive(
    world: World,
    *,
    seed: int,
    start: str | Pose,
    from_room: str,
    to_room: str,
    doors: Sequence[DoorEvent] = (),
    budget: int = 6000,
    observe: Callable[[Simulator, int], None] | None = None,
) -> ReactiveRun:
    """Run one delivery with the reactive baseline until released or ``budget`` steps.

    ``doors`` are applied at their steps, as the experiments' scenario scripts do;
    ``observe`` is called after every step (for metrics).
    """
    sim = Simulator(world, seed, start=start)
    schedule = sorted(doors, key=lambda d: d.step)

    def apply_doors() -> None:
        while schedule and schedule[0].step <= sim.step_count:
            event = schedule.pop(0)
            sim.set_door(event.room, event.open)

    apply_doors()
    sim.place_parcel(from_room)
    turn_backs = 0
    modules: list[tuple[int, str, str | None]] = []
    last: tuple[str, str | None] | None = None

    def act(command: MotorCommand, module: str, behaviour: str | None) -> None:
        nonlocal last
        sim.step(command)
        if (module, behaviour) != last:
            last = (module, behaviour)
            modules.append((sim.step_count, module, behaviour))
        if observe is not None:
            observe(sim, sim.step_count)
        apply_doors()

    for module, params in delivery_calls(from_room, to_room):
        kwargs: dict[str, Any] = dict(params)
        controller = create_controller(module, **kwargs)
        controller.reset()
        while True:
            if sim.step_count >= budget:
                return ReactiveRun(sim, sim.step_count, False, turn_backs, modules)
            control = controller.step(sim.percept())
            if control.status is ModuleStatus.SUCCEEDED:
                act(control.command, control.module, control.behaviour)
                break
            standing = abs(control.command.left) + abs(control.command.right) < 1e-6
            if control.status is ModuleStatus.BLOCKED and standing:
                # No waiting: back off, turn round, and start the module over.
                turn_backs += 1
                for _ in range(BACK_OFF_STEPS):
                    act(MotorCommand(-0.6, -0.6), "reactive", "back_off")
                for _ in range(TURN_STEPS):
                    act(MotorCommand(-1.0, 1.0), "reactive", "turn_round")
                controller = create_controller(module, **kwargs)
                controller.reset()
                continue
            act(control.command, control.module, control.behaviour)
    return ReactiveRun(sim, sim.step_count, True, turn_backs, modules)
