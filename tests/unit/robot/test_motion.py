from __future__ import annotations

import itertools
import math

from app.core.percept import MotorCommand
from app.robot import SimConfig, World

from .conftest import drive, place


def test_equal_wheel_speeds_drive_straight_at_the_commanded_speed(office: World) -> None:
    sim = place(office, 100.0, 650.0, 0.0)
    drive(sim, 0.8, 0.8, 100)  # 6.4 s at 80 mm/s
    pose = sim.pose()
    expected = 0.8 * 100.0 * 100 * 0.064
    assert abs((pose.x - 100.0) - expected) / expected < 0.02
    assert abs(pose.y - 650.0) < 0.01
    assert abs(pose.heading) < 1e-6


def test_opposite_wheel_speeds_turn_on_the_spot(office: World) -> None:
    sim = place(office, 750.0, 650.0, 0.0)
    drive(sim, -0.5, 0.5, 10)
    pose = sim.pose()
    rate = 2 * 0.5 * 100.0 / 53.0  # rad/s, wheel base 53 mm
    assert math.hypot(pose.x - 750.0, pose.y - 650.0) < 0.01
    assert abs(pose.heading - rate * 10 * 0.064) < 0.01


def test_commands_beyond_full_speed_are_clipped(office: World) -> None:
    fast = place(office, 100.0, 650.0, 0.0)
    full = place(office, 100.0, 650.0, 0.0)
    drive(fast, 3.0, 3.0, 20)
    drive(full, 1.0, 1.0, 20)
    assert fast.pose() == full.pose()
    assert abs(full.pose().x - 100.0 - 128.0) < 1.0  # 20 steps x 6.4 mm


def test_driving_at_a_wall_raises_front_ir_steadily_and_the_wall_stops_the_robot(
    office: World,
) -> None:
    # Facing the corridor's south wall (y = 500, 2 mm thick) from 120 mm away.
    sim = place(office, 100.0, 620.0, -math.pi / 2)
    front: list[float] = []
    ys: list[float] = []
    for _ in range(60):
        result = sim.step(MotorCommand(0.5, 0.5))
        front.append((result.percept.ir[2] + result.percept.ir[3]) / 2)
        ys.append(sim.pose().y)
    # Until contact, every reading beats the one three steps (9.6 mm) earlier.
    approach = [i for i, y in enumerate(ys) if y > 502.0 + 35.0 + 1.0]
    rising = [front[i] > front[i - 3] for i in approach[3:] if front[i - 3] > 20.0]
    assert rising and all(rising)
    assert max(front[-10:]) > 900.0
    assert front[0] < 30.0
    # The wall, not the controller, stopped it: the last 20 steps did not move it.
    assert abs(ys[-1] - ys[-20]) < 0.05
    assert abs(ys[-1] - (500.0 + 2.0 + 35.0)) < 0.5
    assert sim.ground_truth().collisions == 1


def test_ir_rises_monotonically_without_noise(office: World) -> None:
    sim = place(office, 100.0, 620.0, -math.pi / 2, config=SimConfig(noise=0.0))
    readings = []
    for _ in range(60):
        readings.append(sim.step(MotorCommand(0.3, 0.3)).percept.ir[2])
    assert all(b >= a for a, b in itertools.pairwise(readings))
    assert readings[0] == 0.0 and readings[-1] > 950.0


def test_energy_sums_wheel_speeds(office: World) -> None:
    sim = place(office, 750.0, 650.0, 0.0)
    drive(sim, 0.5, -0.25, 10)
    assert sim.ground_truth().energy == 7.5
