"""Top-down pictures of the office with OpenCV, saved as PNG.

North (+y) is up.  Walls are dark grey, each door is drawn in its colour (black
when closed), lamps are pale yellow discs with their glow, objects are brown
discs, the robot is a white disc with a line showing its heading, and its trail is
a thin blue line.  Region names are written at their centres.  When an office holds
several robots, each gets its own outline and trail colour and is labelled with its id.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from app.robot.camera import Image
from app.robot.colours import CLOSED_DOOR, DOOR_COLOURS, FLOOR_TOP_DOWN
from app.robot.types import GroundTruth, Pose, SimConfig
from app.robot.world import World

_MARGIN = 20
_WALL_BGR = (70, 70, 70)
_LAMP_BGR = (150, 240, 255)
_OBJECT_BGR = (40, 90, 150)
_TRAIL_BGR = (200, 120, 40)
_ROBOT_BGR = (255, 255, 255)
_OUTLINE_BGR = (30, 30, 30)
_FLEET_BGR = ((30, 30, 30), (170, 40, 170), (0, 120, 230), (120, 90, 0), (60, 60, 180))
"""Outline and trail colours of a fleet's robots, in fleet order (then repeating)."""


class RobotOnMap(Protocol):
    """What the picture needs of one robot (a solo simulator or a fleet's robot)."""

    @property
    def robot_id(self) -> str: ...

    @property
    def trail(self) -> list[tuple[float, float]]: ...

    def pose(self) -> Pose: ...

    def ground_truth(self) -> GroundTruth: ...


class OfficeOnMap(Protocol):
    """What the picture needs of an office: a solo simulator, a fleet or a fleet's robot."""

    @property
    def world(self) -> World: ...

    @property
    def config(self) -> SimConfig: ...

    def doors(self) -> dict[str, bool]: ...

    def office_robots(self) -> Sequence[RobotOnMap]:
        """Every robot of the office, in fleet order."""
        ...


def render_image(
    sim: OfficeOnMap,
    *,
    trail: Sequence[tuple[float, float]] | None = None,
    scale: float = 0.5,
) -> Image:
    """Draw the office's current state, every robot in it; ``scale`` is px per mm.

    ``trail`` defaults to the robot's own trail; pass ``()`` for none.  An office with
    several robots draws each with its own trail, outline colour and id label, and
    ``trail`` is ignored.
    """
    views = tuple(sim.office_robots())
    several = len(views) > 1
    world = sim.world
    w_px = round(world.size[0] * scale) + 2 * _MARGIN
    h_px = round(world.size[1] * scale) + 2 * _MARGIN

    def px(x: float, y: float) -> tuple[int, int]:
        return (
            round(_MARGIN + x * scale),
            round(h_px - _MARGIN - y * scale),
        )

    img: Image = np.full((h_px, w_px, 3), FLOOR_TOP_DOWN, dtype=np.uint8)
    for region in world.regions:
        x0, y0, x1, y1 = region.rect
        if region.kind == "room":
            tint = np.array(DOOR_COLOURS[world.door_colour(region.name)], dtype=np.float64)
            fill = tuple(int(v) for v in (0.9 * 255 + 0.1 * tint))
            cv2.rectangle(img, px(x0, y1), px(x1, y0), fill, thickness=-1)
    for lamp in world.lights:
        glow = img.copy()
        radius = int(120 * scale)
        cv2.circle(glow, px(*lamp.at), radius, _LAMP_BGR, thickness=-1, lineType=cv2.LINE_AA)
        img = np.asarray(cv2.addWeighted(glow, 0.35, img, 0.65, 0.0), dtype=np.uint8)
    for wall in world.walls:
        cv2.line(img, px(*wall.a), px(*wall.b), _WALL_BGR, thickness=4, lineType=cv2.LINE_AA)
    doors = sim.doors()
    for door in world.doors:
        colour = DOOR_COLOURS[door.colour] if doors[door.room] else CLOSED_DOOR
        cv2.line(img, px(*door.a), px(*door.b), colour, thickness=7, lineType=cv2.LINE_AA)
    for region in world.regions:
        x0, _, _, y1 = region.rect
        cv2.putText(
            img,
            region.name,
            px(x0 + 12, y1 - 40),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.45,
            (60, 60, 60),
            1,
            cv2.LINE_AA,
        )
    for lamp in world.lights:
        cv2.circle(img, px(*lamp.at), 5, (0, 200, 255), thickness=-1, lineType=cv2.LINE_AA)
    robot_radius = sim.config.robot.radius
    for i, view in enumerate(views):
        points = view.trail if trail is None or several else list(trail)
        colour = _FLEET_BGR[i % len(_FLEET_BGR)] if several else _TRAIL_BGR
        if len(points) >= 2:
            poly = np.array([px(x, y) for x, y in points], dtype=np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [poly], False, colour, thickness=1, lineType=cv2.LINE_AA)
    truth = views[0].ground_truth()
    for obj in truth.objects:
        radius = max(2, round(10 * scale))
        cv2.circle(img, px(obj.x, obj.y), radius, _OBJECT_BGR, thickness=-1, lineType=cv2.LINE_AA)
    r_px = max(3, round(robot_radius * scale))
    for i, view in enumerate(views):
        outline = _FLEET_BGR[i % len(_FLEET_BGR)] if several else _OUTLINE_BGR
        pose = view.pose()
        centre = px(pose.x, pose.y)
        cv2.circle(img, centre, r_px, _ROBOT_BGR, thickness=-1, lineType=cv2.LINE_AA)
        cv2.circle(img, centre, r_px, outline, thickness=2, lineType=cv2.LINE_AA)
        tip = px(
            pose.x + robot_radius * math.cos(pose.heading),
            pose.y + robot_radius * math.sin(pose.heading),
        )
        cv2.line(img, centre, tip, outline, thickness=2, lineType=cv2.LINE_AA)
        if several:
            cv2.putText(
                img,
                view.robot_id,
                (centre[0] + r_px + 2, centre[1] - r_px),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.4,
                outline,
                1,
                cv2.LINE_AA,
            )
    return img


def render_png(
    sim: OfficeOnMap,
    path: str | Path,
    *,
    trail: Sequence[tuple[float, float]] | None = None,
    scale: float = 0.5,
) -> Path:
    """Draw the office (see :func:`render_image`) and save it as a PNG."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), render_image(sim, trail=trail, scale=scale)):
        raise OSError(f"could not write {out}")
    return out
