"""The office's sensing: what each robot's IR, light sensors, camera and vision report.

One :meth:`OfficeSensing.sense` a robot and step: every ray of the step (the rays of
the eight IR beams, the lines to each lamp, one camera ray a column) is cast in one compiled pass
(:func:`app.robot.raycast.sense_rays`), the noise comes from the robot's own seeded
generator, the camera frame goes through OpenCV (:class:`app.robot.vision.DoorDetector`)
and the room tracker turns the sightings into a belief.  The readable numpy models in
:mod:`app.robot.sensors` and :mod:`app.robot.camera` are the reference the compiled
pass is tested equal to.

Every buffer a step writes (IR distances, light contributions, the camera frame, the
table of what the rays can hit) is made once and reused.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from app.core.percept import IR_MAX, IR_SENSOR_COUNT, DoorSighting, MotorCommand, Percept
from app.robot import raycast
from app.robot.camera import CameraRenderer, Image
from app.robot.colours import CLOSED_DOOR, DOOR_COLOURS, ROBOT_BODY, WALL
from app.robot.localisation import RoomTracker
from app.robot.physics import OfficePhysics, PhysicalRobot, body_angle, body_xy
from app.robot.raycast import SEGMENT_COLUMNS, sense_rays
from app.robot.sensors import FloatArray
from app.robot.types import SimConfig, robot_seed
from app.robot.vision import DoorDetector
from app.robot.world import World

NOISE_BANK_FRAMES = 64
"""Camera noise is drawn from this many pre-generated frames (one RNG draw a frame)."""

_BANK_SALT = 0x43414D
"""Appended to a robot's seed for the generator of its camera-noise bank."""


class RobotSenses:
    """One robot's sensing side: noise generator, camera frame, room tracker, percept.

    The noise generator is seeded with :func:`~app.robot.types.robot_seed`; the bank of
    camera-noise frames comes from a separate generator used only here, so the bank is
    a pure function of the robot's seed.
    """

    def __init__(
        self, index: int, seed: int, world: World, config: SimConfig, belief: str | None
    ) -> None:
        key = robot_seed(seed, index)
        self.rng = np.random.default_rng(key)
        cam = config.camera_model
        bank_rng = np.random.default_rng([*(key if isinstance(key, list) else [key]), _BANK_SALT])
        self.noise_bank: FloatArray = bank_rng.standard_normal(
            (NOISE_BANK_FRAMES, cam.height, cam.width, 3)
        ) * (cam.noise_sd * config.noise)
        self.image: Image = np.zeros((cam.height, cam.width, 3), dtype=np.uint8)
        self.tracker = RoomTracker(
            world.colour_to_room(),
            corridor=world.corridor,
            dt=config.step_seconds,
            robot=config.robot,
            config=config.tracker,
            belief=belief,
        )
        self.percept: Percept | None = None
        self.ir: FloatArray = np.zeros(IR_SENSOR_COUNT)
        self.light: FloatArray = np.zeros(IR_SENSOR_COUNT)
        self.light_parts: FloatArray = np.zeros((IR_SENSOR_COUNT, len(world.lights)))
        self.columns: FloatArray = np.zeros((cam.width, 4))


class OfficeSensing:
    """The sensor models of one office: what the rays can hit, the lamps, the camera."""

    def __init__(self, world: World, config: SimConfig) -> None:
        self.world = world
        self.config = cfg = config
        spec = cfg.robot
        self._sensor_angles = np.asarray(spec.sensor_angles, dtype=np.float64)
        self._beam_offsets = np.ascontiguousarray(cfg.ir_model.beam_offsets())
        self._beam_weights = np.ascontiguousarray(cfg.ir_model.beam_weights())
        self._lamps = np.ascontiguousarray(
            np.asarray(
                [(lt.at[0], lt.at[1], lt.intensity) for lt in world.lights], dtype=np.float64
            ).reshape(-1, 3)
        )
        # Every wall, then every door: the camera sees them all (an open doorway shows
        # its room's colour); IR and light only what blocks (walls and closed doors).
        ends = [(w.a, w.b) for w in world.walls] + [(d.a, d.b) for d in world.doors]
        table = np.zeros((len(ends), SEGMENT_COLUMNS), dtype=np.float64)
        for k, ((ax, ay), (bx, by)) in enumerate(ends):
            table[k, :4] = (ax, ay, bx - ax, by - ay)
        table[:, 4] = np.hypot(table[:, 2], table[:, 3])
        table[:, 5] = 1.0
        self._segments = table
        self._n_walls = len(world.walls)
        self._colours = np.zeros((len(ends), 3), dtype=np.float64)
        self._colours[: self._n_walls] = np.asarray(WALL, dtype=np.float64)
        self._door_colours = np.asarray(
            [DOOR_COLOURS[d.colour] for d in world.doors], dtype=np.float64
        ).reshape(-1, 3)
        self._robot_colour = np.asarray(ROBOT_BODY, dtype=np.float64)
        cam = cfg.camera_model
        renderer = CameraRenderer(cam)
        self._cam_rel = np.ascontiguousarray(renderer.column_angles)
        self._cam_cos_rel = np.ascontiguousarray(renderer.column_cos)
        self._row_offset = np.ascontiguousarray(renderer.row_offset)
        # Each row's level where no surface is seen, rounded as the renderer rounds.
        self._background = np.floor(np.clip(renderer.background_rows + 0.5, 0.0, 255.0))
        if len(world.lights) > raycast.MAX_LAMPS:
            raise ValueError(f"{world.name}: at most {raycast.MAX_LAMPS} lamps")
        params = np.zeros(raycast.PARAMS, dtype=np.float64)
        ir, lm = cfg.ir_model, cfg.light_model
        params[raycast.P_RADIUS] = spec.radius
        params[raycast.P_WALL_RADIUS] = cfg.wall_radius
        params[raycast.P_LIGHT_PEAK] = lm.peak
        params[raycast.P_LIGHT_FALLOFF] = lm.falloff
        params[raycast.P_LIGHT_AMBIENT] = lm.ambient
        params[raycast.P_LIGHT_NOISE_FLOOR] = lm.noise_floor
        params[raycast.P_LIGHT_NOISE_REL] = lm.noise_rel
        params[raycast.P_IR_RANGE] = ir.range
        params[raycast.P_IR_PEAK] = ir.peak
        params[raycast.P_IR_NOISE_FLOOR] = ir.noise_floor
        params[raycast.P_IR_NOISE_REL] = ir.noise_rel
        params[raycast.P_NOISE] = cfg.noise
        params[raycast.P_READING_MAX] = IR_MAX
        params[raycast.P_BAND] = cam.focal * cam.surface_height
        self._params = params
        # Vision looks for the colours this office's doors have (and black): the other
        # colours of the palette can never be in its frames.
        palette = {d.colour: DOOR_COLOURS[d.colour] for d in world.doors}
        self._detector = DoorDetector(cam, palette, cfg.vision)
        self._no_noise = np.zeros((1, 1, 3), dtype=np.float64)
        self._discs = np.zeros((8, 3), dtype=np.float64)
        self._no_robots = np.zeros((0, 3), dtype=np.float64)

    def refresh_doors(self, door_open: Mapping[str, bool]) -> None:
        """Take the doors' states into the ray table (a closed door blocks and is black)."""
        for i, door in enumerate(self.world.doors):
            row = self._n_walls + i
            is_open = door_open[door.room]
            self._segments[row, 5] = 0.0 if is_open else 1.0
            self._colours[row] = self._door_colours[i] if is_open else CLOSED_DOOR

    def _disc_table(self, physics: OfficePhysics, others: FloatArray) -> FloatArray:
        """What the IR beams meet besides walls: objects on the floor, then other robots."""
        n = len(physics.objects) + others.shape[0]
        if self._discs.shape[0] < n:
            self._discs = np.zeros((2 * n, 3), dtype=np.float64)
        table = self._discs
        # A held object is lifted out of the beams.
        rows = [(*body_xy(o.body), o.radius) for o in physics.objects if o.holder is None]
        k = len(rows)
        if rows:
            table[:k] = rows
        if others.shape[0]:
            table[k : k + others.shape[0]] = others
        return table[: k + others.shape[0]]

    def _cast(
        self,
        physics: OfficePhysics,
        robot: PhysicalRobot,
        senses: RobotSenses,
        ir_normal: FloatArray,
        light_normal: FloatArray | None,
        frame: int,
        *,
        camera: bool,
    ) -> None:
        others = physics.robot_discs(robot) if len(physics.robots) > 1 else self._no_robots
        x, y = body_xy(robot.body)
        sense_rays(
            x,
            y,
            body_angle(robot.body),
            self._params,
            self._sensor_angles,
            self._beam_offsets,
            self._beam_weights,
            self._segments,
            self._colours,
            self._disc_table(physics, others),
            others,
            self._lamps,
            self._cam_rel,
            self._cam_cos_rel,
            self._row_offset,
            self._background,
            self._robot_colour,
            senses.noise_bank[frame] if frame >= 0 else self._no_noise,
            ir_normal,
            light_normal if light_normal is not None else ir_normal,
            light_normal is not None,
            camera,
            frame >= 0,
            senses.ir,
            senses.light,
            senses.light_parts,
            senses.columns,
            senses.image,
        )

    def read_ir(
        self, physics: OfficePhysics, robot: PhysicalRobot, senses: RobotSenses
    ) -> FloatArray:
        """The robot's eight IR readings now (0..1023), noise from its own generator."""
        normal = senses.rng.standard_normal(IR_SENSOR_COUNT)
        self._cast(physics, robot, senses, normal, None, -1, camera=False)
        return senses.ir.copy()

    def sense(
        self,
        physics: OfficePhysics,
        robot: PhysicalRobot,
        senses: RobotSenses,
        command: MotorCommand,
    ) -> Percept:
        """Read every sensor of ``robot`` and update its tracker (``command``: its last wheels)."""
        cfg = self.config
        rng = senses.rng
        # The draws in the reference's order: IR, light, the camera's noise frame.
        ir_normal = rng.standard_normal(IR_SENSOR_COUNT)
        light_normal = rng.standard_normal(IR_SENSOR_COUNT) if cfg.light else None
        frame = int(rng.integers(NOISE_BANK_FRAMES)) if cfg.camera and cfg.noise > 0 else -1
        # Lamps hang above the robots, so only walls and closed doors shade them.
        self._cast(physics, robot, senses, ir_normal, light_normal, frame, camera=cfg.camera)
        light_t = tuple(senses.light.tolist()) if cfg.light else (0.0,) * IR_SENSOR_COUNT
        doors: tuple[DoorSighting, ...] = ()
        if cfg.camera:
            doors = self._detector.detect(senses.image)
        ir_t = tuple(senses.ir.tolist())
        belief = senses.tracker.update(doors, ir_t, command)
        return Percept(
            ir=ir_t,
            light=light_t,
            doors=doors,
            holding=robot.held is not None,
            object_in_reach=physics.in_reach(robot) is not None,
            believed_room=belief,
            odometry=senses.tracker.odometry,
        )
