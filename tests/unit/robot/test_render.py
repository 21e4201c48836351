from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from app.robot import Simulator, World, render_png
from app.robot.colours import DOOR_COLOURS

from .conftest import drive


def test_the_top_down_png_shows_doors_in_their_colours_and_the_robot(
    office: World, tmp_path: Path
) -> None:
    sim = Simulator(office, seed=1, start="corridor")
    drive(sim, 1.0, 0.9, 40)
    sim.set_door("room2", False)
    path = render_png(sim, tmp_path / "office.png")
    img = cv2.imread(str(path))
    assert img.shape == (690, 790, 3)  # 0.5 px/mm plus a 20 px margin

    def pixel(x: float, y: float) -> np.ndarray:
        return img[round(690 - 20 - y * 0.5), round(20 + x * 0.5)].astype(int)

    assert np.abs(pixel(300, 800) - DOOR_COLOURS["red"]).max() < 40  # room1's door
    assert pixel(1200, 800).max() < 40  # room2's door, closed: black
    pose = sim.pose()
    assert pixel(pose.x - 20 * np.cos(pose.heading), pose.y).min() > 200  # the white robot
