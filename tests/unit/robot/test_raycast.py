"""The compiled ray pass equals the numpy sensor models bit for bit, on random scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.percept import IR_SENSOR_COUNT
from app.robot import SimConfig, World
from app.robot.camera import CameraRenderer
from app.robot.colours import CLOSED_DOOR, DOOR_COLOURS, ROBOT_BODY, WALL
from app.robot.perception import OfficeSensing
from app.robot.raycast import _pairwise_sum, sense_rays
from app.robot.sensors import IrModel, Segments, ir_beam_distances


def _reference(
    world: World,
    cfg: SimConfig,
    doors: dict[str, bool],
    pose: tuple[float, float, float],
    discs: np.ndarray,
    robots: np.ndarray,
    normals: tuple[np.ndarray, np.ndarray],
    frame: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IR, light and camera frame from the readable numpy models."""
    x, y, heading = pose
    walls = [(w.a[0], w.a[1], w.b[0], w.b[1]) for w in world.walls]
    door_xy = [(d.a[0], d.a[1], d.b[0], d.b[1]) for d in world.doors]
    closed = [xy for xy, d in zip(door_xy, world.doors, strict=True) if not doors[d.room]]
    blockers = Segments.from_points(walls + closed)
    view = Segments.from_points(walls + door_xy)
    colours = np.asarray(
        [WALL] * len(walls)
        + [DOOR_COLOURS[d.colour] if doors[d.room] else CLOSED_DOOR for d in world.doors],
        dtype=np.float64,
    )
    angles = np.asarray(cfg.robot.sensor_angles)
    sdir = heading + angles
    sx = x + cfg.robot.radius * np.cos(sdir)
    sy = y + cfg.robot.radius * np.sin(sdir)
    beams = ir_beam_distances(
        x,
        y,
        heading,
        angles,
        cfg.robot.radius,
        cfg.wall_radius,
        cfg.ir_model.beam_offsets(),
        blockers,
        discs,
    )
    ir = cfg.ir_model.with_noise(beams, normals[0], cfg.noise)
    lamps = np.asarray([(lt.at[0], lt.at[1], lt.intensity) for lt in world.lights])
    ideal = cfg.light_model.ideal(sx, sy, sdir, lamps, blockers)
    light = cfg.light_model.with_noise(ideal, normals[1], cfg.noise)
    image = CameraRenderer(cfg.camera_model).render(
        x,
        y,
        heading,
        view,
        colours,
        discs=(robots[:, 0], robots[:, 1], robots[:, 2]) if robots.shape[0] else None,
        disc_colour=np.asarray(ROBOT_BODY, dtype=np.float64),
    )
    noisy = np.clip(image + frame, 0.0, 255.0).astype(np.uint8)
    return ir, light, noisy


_BEAMS = (
    IrModel(),
    IrModel(beam_rays=3, beam_half_width=0.35),
    IrModel(beam_rays=5, beam_half_width=0.5, beam_edge_weight=0.6),
)


@pytest.mark.parametrize("scene", range(60))
def test_the_compiled_pass_equals_the_numpy_models(office: World, scene: int) -> None:
    rng = np.random.default_rng([scene, 19])
    # The default (one ray a sensor), a three-ray beam and a wide beam with weaker edges.
    cfg = SimConfig(ir_model=_BEAMS[scene % len(_BEAMS)])
    doors = {d.room: bool(rng.random() < 0.6) for d in office.doors}
    sensing = OfficeSensing(office, cfg)
    sensing.refresh_doors(doors)
    pose = (float(rng.uniform(60, 1440)), float(rng.uniform(30, 1270)), float(rng.uniform(-7, 7)))
    # Discs close to the robot, so that the IR beams and the camera really meet them.
    near = np.asarray(pose[:2]) + rng.uniform(-120, 120, (int(rng.integers(0, 4)), 2))
    discs = np.column_stack([near, rng.uniform(5, 35, near.shape[0])])
    robots = discs[: int(rng.integers(0, discs.shape[0] + 1))].copy()
    robots[:, 2] = cfg.robot.radius
    normals = (rng.standard_normal(IR_SENSOR_COUNT), rng.standard_normal(IR_SENSOR_COUNT))
    cam = cfg.camera_model
    frame = rng.standard_normal((cam.height, cam.width, 3)) * cam.noise_sd
    ir = np.zeros(IR_SENSOR_COUNT)
    light = np.zeros(IR_SENSOR_COUNT)
    parts = np.zeros((IR_SENSOR_COUNT, len(office.lights)))
    image = np.zeros((cam.height, cam.width, 3), dtype=np.uint8)
    sense_rays(
        *pose,
        sensing._params,
        sensing._sensor_angles,
        sensing._beam_offsets,
        sensing._beam_weights,
        sensing._segments,
        sensing._colours,
        np.ascontiguousarray(discs),
        np.ascontiguousarray(robots),
        sensing._lamps,
        sensing._cam_rel,
        sensing._cam_cos_rel,
        sensing._row_offset,
        sensing._background,
        sensing._robot_colour,
        frame,
        normals[0],
        normals[1],
        True,
        True,
        True,
        ir,
        light,
        parts,
        np.zeros((cam.width, 4)),
        image,
    )
    want_ir, want_light, want_image = _reference(
        office, cfg, doors, pose, discs, robots, normals, frame
    )
    # Exactly equal, not approximately: same operations in the same order.
    assert ir.tolist() == want_ir.tolist()
    assert light.tolist() == want_light.tolist()
    assert np.array_equal(image, want_image)


@pytest.mark.parametrize("n", [1, 4, 7, 8, 9, 16, 23, 64, 128])
def test_lamp_sums_add_up_in_numpys_order(n: int) -> None:
    rows = np.random.default_rng(n).uniform(0.0, 900.0, (200, n))
    assert [_pairwise_sum(row, n) for row in rows] == rows.sum(axis=1).tolist()
    assert math.isfinite(_pairwise_sum(rows[0], n))


def test_a_wide_beam_senses_a_post_end_off_its_axis() -> None:
    # A wall end 25 mm ahead and 8 mm to the side of a sensor: one ray misses it.
    blockers = Segments.from_points([(25.0, 8.0, 25.0, 200.0)])
    none = np.zeros((0, 3))
    angles = np.zeros(1)
    narrow = IrModel(beam_rays=1, beam_half_width=0.0)
    wide = IrModel(beam_rays=3, beam_half_width=0.35)
    one = ir_beam_distances(
        -35.0, 0.0, 0.0, angles, 35.0, 2.0, narrow.beam_offsets(), blockers, none
    )
    cone = ir_beam_distances(
        -35.0, 0.0, 0.0, angles, 35.0, 2.0, wide.beam_offsets(), blockers, none
    )
    assert narrow.beam_ideal(one).tolist() == [0.0]
    assert wide.beam_ideal(cone)[0] > 200.0
