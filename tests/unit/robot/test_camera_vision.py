from __future__ import annotations

import math

import cv2
import numpy as np

from app.core.percept import BLACK, MotorCommand
from app.robot import World
from app.robot.camera import CameraModel
from app.robot.colours import CEILING, DOOR_COLOURS, WALL
from app.robot.vision import DoorDetector

from .conftest import drive, place

NORTH = math.pi / 2


def test_facing_room1s_open_door_vision_sees_red_straight_ahead(office: World) -> None:
    sim = place(office, 300.0, 650.0, NORTH)  # corridor centre, in front of room1's door
    doors = sim.percept().doors
    assert doors[0].colour == "red"
    assert abs(doors[0].bearing) < 0.05
    assert doors[0].width > 0.8 and doors[0].height == 1.0
    assert BLACK not in {d.colour for d in doors}


def test_a_closed_door_is_seen_black_and_cannot_be_passed(office: World) -> None:
    sim = place(office, 300.0, 650.0, NORTH)
    sim.set_door("room1", False)
    doors = sim.step(MotorCommand.stop()).percept.doors
    assert doors[0].colour == BLACK
    assert abs(doors[0].bearing) < 0.05
    assert "red" not in {d.colour for d in doors}
    drive(sim, 1.0, 1.0, 60)  # would carry it 384 mm, well into room1
    assert sim.pose().y < 800.0 - 35.0
    assert sim.ground_truth().region == "corridor"
    assert sim.ground_truth().collisions == 1
    sim.set_door("room1", True)
    drive(sim, 1.0, 1.0, 30)
    assert sim.ground_truth().region == "room1"


def test_a_far_door_is_smaller_and_off_centre_doors_have_signed_bearings(office: World) -> None:
    # From the corridor's west end looking east, room1's and room3's doors are at
    # the edges of the view: red on the left (positive bearing), blue on the right.
    sim = place(office, 80.0, 650.0, 0.0)
    seen = {d.colour: d for d in sim.percept().doors}
    assert seen["red"].bearing > 0.2
    assert seen["blue"].bearing < -0.05
    near = place(office, 300.0, 650.0, NORTH).percept().doors[0]
    far = place(office, 300.0, 520.0, NORTH).percept().doors[0]
    assert far.colour == "red" and far.width < near.width and far.height < near.height


def test_from_inside_a_room_the_way_out_shows_the_rooms_colour(office: World) -> None:
    sim = place(office, 1200.0, 1050.0, -NORTH)  # room2, facing its door
    assert sim.percept().doors[0].colour == "green"


def test_detector_finds_a_synthetic_blob_and_ignores_grey() -> None:
    cam = CameraModel()
    img = np.full((cam.height, cam.width, 3), WALL, dtype=np.uint8)
    img[:5] = CEILING
    assert DoorDetector(cam).detect(img) == ()
    cv2.rectangle(img, (60, 10), (69, 19), DOOR_COLOURS["blue"], thickness=-1)
    (found,) = DoorDetector(cam).detect(img)
    assert found.colour == "blue"
    assert found.width == 10 / 80 and found.height == 10 / 30
    assert found.bearing == cam.bearing_of(65.0) < 0
