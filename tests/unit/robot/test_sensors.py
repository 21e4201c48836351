from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.percept import MotorCommand
from app.robot import World, parse_world, world_data
from app.robot.sensors import Segments, blocked, cast_discs, cast_segments

from .conftest import place

LIGHT = (520.0, 1120.0)  # room1's lamp


@pytest.fixture(scope="module")
def one_lamp() -> World:
    data = world_data()
    data["lights"] = data["lights"][:1]
    return parse_world(data, source="one-lamp")


def _bearing_to_light(x: float, y: float) -> float:
    return math.atan2(LIGHT[1] - y, LIGHT[0] - x)


def test_light_sensors_facing_the_lamp_read_higher_than_facing_away(one_lamp: World) -> None:
    x, y = 300.0, 900.0  # inside room1, 310 mm from the lamp
    toward = place(one_lamp, x, y, _bearing_to_light(x, y)).percept().light
    away = place(one_lamp, x, y, _bearing_to_light(x, y) + math.pi).percept().light
    front = (toward[2] + toward[3]) / 2
    assert front > 350.0
    assert (away[2] + away[3]) / 2 < 40.0
    # Facing away, the back sensors see it instead.
    assert (away[6] + away[7]) / 2 > 350.0


def test_the_lamp_is_sensed_from_the_rooms_doorway(one_lamp: World) -> None:
    x, y = 300.0, 800.0
    reading = max(place(one_lamp, x, y, _bearing_to_light(x, y)).percept().light)
    assert reading > 200.0


def test_a_wall_between_sensor_and_lamp_blocks_the_light(one_lamp: World) -> None:
    x, y = 1050.0, 650.0  # corridor; the line to room1's lamp crosses the wall at y = 800
    blocked_view = place(one_lamp, x, y, _bearing_to_light(x, y)).percept().light
    assert max(blocked_view) < 40.0  # ambient only
    # Through room1's open door the same lamp is seen; closing the door blocks it.
    x, y = 300.0, 650.0
    sim = place(one_lamp, x, y, _bearing_to_light(x, y))
    open_reading = max(sim.percept().light)
    sim.set_door("room1", False)
    closed_reading = max(sim.step(MotorCommand.stop()).percept.light)
    assert open_reading > 120.0
    assert closed_reading < 40.0


def test_ir_reads_nothing_in_open_space_and_sees_objects(office: World) -> None:
    clear = place(office, 750.0, 650.0, 0.0).percept().ir
    assert max(clear) < 30.0
    # parcel1 (a 10 mm disc at (520, 1120)) 20 mm ahead, 8 mm left: in sensor 2's beam.
    near = place(office, 520.0 - 10.0 - 20.0 - 35.0, 1112.0, 0.0).percept().ir
    assert near[2] > 300.0
    assert near[5] < 30.0


def test_ray_casts_hit_the_nearest_segment_and_disc() -> None:
    segs = Segments.from_points([(10.0, -5.0, 10.0, 5.0), (20.0, -5.0, 20.0, 5.0)])
    ox = np.zeros(3)
    oy = np.array([0.0, 0.0, 8.0])
    dx = np.array([1.0, -1.0, 1.0])
    dy = np.zeros(3)
    dist, idx = cast_segments(ox, oy, dx, dy, segs)
    assert dist[0] == pytest.approx(10.0) and idx[0] == 0
    assert math.isinf(dist[1]) and idx[1] == -1
    assert math.isinf(dist[2])
    d = cast_discs(ox, oy, dx, dy, np.array([30.0]), np.array([0.0]), np.array([2.0]))
    assert d[0] == pytest.approx(28.0) and math.isinf(d[1])
    crossing = blocked(
        np.array([0.0, 0.0]), np.array([0.0, 0.0]), np.array([15.0, 5.0]), np.zeros(2), segs
    )
    assert crossing.tolist() == [True, False]
