from __future__ import annotations

import pytest

from app.core.percept import MotorCommand
from app.robot import Pose, SimConfig, Simulator, World, load_world


@pytest.fixture(scope="session")
def office() -> World:
    return load_world()


def drive(sim: Simulator, left: float, right: float, steps: int) -> None:
    """Send the same wheel command for ``steps`` steps."""
    for _ in range(steps):
        sim.step(MotorCommand(left, right))


def place(
    world: World, x: float, y: float, heading: float, *, config: SimConfig | None = None
) -> Simulator:
    """A simulator with the robot at a pose (mm, radians), seed 7."""
    return Simulator(world, seed=7, start=Pose(x, y, heading), config=config)
