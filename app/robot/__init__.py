"""The simulated office and robot: world files, pymunk physics, sensors, vision.

The public API::

    world = load_world()                       # or load_world(path) / name="office"
    sim = Simulator(world, seed=1, start="corridor")
    result = sim.step(MotorCommand(0.5, 0.5))  # -> StepResult(step, percept, grip, bumped)
    sim.set_door("room1", False)
    truth = sim.ground_truth()
    snap = sim.snapshot(); sim2 = Simulator.restore(world, snap)
    render_png(sim, "office.png")
    fleet = Fleet(world, seed=1)               # the world file's robots in one office
    fleet.step({"r1": MotorCommand(1, 1)})     # one tick for every robot

Only this package imports pymunk.
"""

from __future__ import annotations

from app.robot.body import LocalBody, RobotBody
from app.robot.fleet import Fleet, FleetRobot
from app.robot.localisation import RoomTracker, TrackerConfig
from app.robot.render import render_image, render_png
from app.robot.sim import GroundTruth, ObjectTruth, Pose, SimConfig, Simulator, StepResult
from app.robot.world import (
    RobotPlacement,
    World,
    WorldError,
    load_world,
    parse_world,
    world_data,
)

__all__ = [
    "Fleet",
    "FleetRobot",
    "GroundTruth",
    "LocalBody",
    "ObjectTruth",
    "Pose",
    "RobotBody",
    "RobotPlacement",
    "RoomTracker",
    "SimConfig",
    "Simulator",
    "StepResult",
    "TrackerConfig",
    "World",
    "WorldError",
    "load_world",
    "parse_world",
    "render_image",
    "render_png",
    "world_data",
]
