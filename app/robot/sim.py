"""The office simulator: pymunk physics, a Khepera II-like robot and its sensors.

One :meth:`Simulator.step` is one control cycle of ``SimConfig.step_seconds``
(64 ms): the command's wheel speeds drive the robot through ``substeps`` fixed
physics sub-steps, then every sensor is read and the room tracker updated.  The
simulator is synchronous and reads no clock; pacing belongs to its caller.

Motion is physical.  The wheels act through a kinematic control body that moves
at the velocity the wheel speeds ask for; velocity-only joints with a bounded
force drag the robot along (the scheme of pymunk's top-down examples), and
pymunk resolves contacts, so a wall stops the robot however it is commanded and
the robot cannot slide sideways.  Objects are dynamic discs that the floor's
friction slows after each control step; a gripped object hangs from the robot by
a pivot joint.  Positions are only ever written at spawn and on restore.

Exact snapshots: everything pymunk carries from one control step to the next is
either saved (bodies, cached contacts, see ``physics_state``) or deliberately
absent at step boundaries (joints are made afresh each step; the last sub-step
carries no overlap correction; a spatial hash rather than a tree, whose order
depends on history).

Several robots: the physics, doors and objects live in one office engine
(``_Office``) that holds any number of robots, each with its own body, wheels,
gripper, sensors, noise generator, room tracker, energy and collision counts.  A
:class:`Simulator` is one robot's view of an office: built on its own it owns a
one-robot office (the classic single-robot simulator); :class:`app.robot.fleet.Fleet`
builds an office of several and hands out one view per robot.

Units: mm, mm/s, radians, grams; time in seconds for physics, steps for everything
the robot's software sees.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pymunk

from app.core.percept import (
    IR_SENSOR_COUNT,
    DoorSighting,
    GripperAction,
    MotorCommand,
    Percept,
)
from app.robot.camera import CameraModel, CameraRenderer, Image
from app.robot.colours import CLOSED_DOOR, DOOR_COLOURS, ROBOT_BODY, WALL
from app.robot.khepera import KHEPERA_II, RobotSpec
from app.robot.localisation import RoomTracker, TrackerConfig
from app.robot.physics_state import load_contacts, save_contacts
from app.robot.sensors import FloatArray, IrModel, LightModel, Segments, cast_discs, cast_segments
from app.robot.vision import DoorDetector, VisionConfig
from app.robot.world import StartPose, World

SNAPSHOT_FORMAT = 2
"""Version of the :meth:`Simulator.snapshot` dictionary layout."""

# Collision categories (bit masks).  A held object is lifted clear of the floor, so
# it meets only walls and closed doors; an open door meets nothing; robots meet
# walls, objects on the floor and each other.
_CAT_WALL = 0b0001
_CAT_ROBOT = 0b0010
_CAT_OBJECT = 0b0100
_CAT_HELD = 0b1000
_ALL = 0b1111
_CT_ROBOT = 1
_CT_WALL = 2

_WALL_FILTER = pymunk.ShapeFilter(categories=_CAT_WALL, mask=_ALL)
_OPEN_DOOR_FILTER = pymunk.ShapeFilter(categories=0, mask=0)
_ROBOT_FILTER = pymunk.ShapeFilter(categories=_CAT_ROBOT, mask=_CAT_WALL | _CAT_OBJECT | _CAT_ROBOT)
_OBJECT_FILTER = pymunk.ShapeFilter(categories=_CAT_OBJECT, mask=_ALL & ~_CAT_HELD)
_HELD_FILTER = pymunk.ShapeFilter(categories=_CAT_HELD, mask=_CAT_WALL)

_SNAPSHOT_TRAIL = 500
"""How many recent trail points a snapshot keeps."""

_NOISE_BANK_FRAMES = 64
"""Camera noise is drawn from this many pre-generated frames (one RNG draw a frame)."""

PARCEL_SPOT_TOLERANCE = 30.0
"""An object whose centre is this close (mm) to a room's object spot "lies at the spot"."""


@dataclass(frozen=True, slots=True)
class SimConfig:
    """How the simulator runs.

    ``step_seconds`` is one control step (64 ms); ``substeps`` fixed physics steps
    make one control step.  ``noise`` scales every sensor's noise (0 = exact
    readings).  ``light`` and ``camera`` switch those sensors (and vision and the
    tracker's input) off for IR-only runs.
    """

    step_seconds: float = 0.064
    substeps: int = 16
    noise: float = 1.0
    light: bool = True
    camera: bool = True
    robot: RobotSpec = KHEPERA_II
    ir_model: IrModel = field(default_factory=IrModel)
    light_model: LightModel = field(default_factory=LightModel)
    camera_model: CameraModel = field(default_factory=CameraModel)
    vision: VisionConfig = field(default_factory=VisionConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    wall_radius: float = 2.0
    """Half the thickness (mm) of walls and doors."""
    object_mass: float = 10.0
    """Mass (g) of each deliverable object."""
    floor_deceleration: float = 500.0
    """How fast (mm/s²) the floor's friction stops a sliding object."""
    drive_force: float = 5.0e6
    """Largest force (g·mm/s²) the wheels exert; enough to reach top speed in one sub-step."""
    trail_length: int = 20000
    """How many past positions the trail keeps."""


@dataclass(frozen=True, slots=True)
class Pose:
    """Position (mm) and heading (radians, counter-clockwise from +x)."""

    x: float
    y: float
    heading: float


@dataclass(frozen=True, slots=True)
class ObjectTruth:
    """Where an object really is: position (mm), region name (or ``None``), whether held."""

    name: str
    x: float
    y: float
    region: str | None
    held: bool


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """The true state, for display and metrics only (never for the robot's software).

    ``energy`` is Σ over steps of ``|left| + |right|`` (commanded wheel fractions after
    clipping); ``collisions`` counts the times the robot came into contact with a wall
    or closed door (or, in a fleet, another robot).  ``objects`` and ``doors`` are the
    shared office's; the rest is this robot's.
    """

    step: int
    pose: Pose
    region: str | None
    objects: tuple[ObjectTruth, ...]
    holding: str | None
    doors: Mapping[str, bool]
    energy: float
    collisions: int
    believed_room: str | None


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one step produced.

    ``grip`` is ``True``/``False`` when the command asked to grip or release and it
    succeeded or failed, ``None`` when it asked nothing.  ``bumped`` is whether the
    robot hit a wall, closed door or (in a fleet) another robot during this step.
    """

    step: int
    percept: Percept
    grip: bool | None
    bumped: bool


@dataclass(slots=True)
class _Object:
    name: str
    body: pymunk.Body
    shape: pymunk.Circle
    holder: _Bot | None = None
    """The robot whose gripper holds the object, or ``None`` when it lies on the floor."""


class ParcelError(ValueError):
    """A parcel action that cannot be done: unknown room or object, or the robot holds it."""


def robot_seed(seed: int, index: int) -> int | list[int]:
    """The seed of the noise generator of robot number ``index`` (0-based) of an office.

    The first robot uses ``seed`` itself, so a one-robot office is the classic
    single-robot simulator bit for bit; robot ``k > 0`` uses ``[seed, k]``.
    """
    return int(seed) if index == 0 else [int(seed), int(index)]


class _Bot:
    """One robot of an office: its body and drive, gripper, sensor state and counters."""

    def __init__(self, robot_id: str, index: int, seed: int, body: pymunk.Body) -> None:
        self.id = robot_id
        self.index = index
        key = robot_seed(seed, index)
        self.rng = np.random.default_rng(key)
        self.bank_key = [*(key if isinstance(key, list) else [key]), 0x43414D]
        self.body = body
        self.shape: pymunk.Circle | None = None
        self.control: pymunk.Body | None = None
        self.held: _Object | None = None
        self.grip_anchor: tuple[float, float] | None = None
        self.energy = 0.0
        self.collisions = 0
        self.bumped = False
        self.trail: deque[tuple[float, float]] = deque()
        self.tracker: RoomTracker | None = None
        self.noise_bank: FloatArray | None = None
        self.image: Image | None = None
        self.percept: Percept | None = None


class _Office:
    """The shared office: one pymunk space, walls, doors, objects and N robots.

    ``spawns`` lists each robot's id, start pose and starting belief, in fleet order;
    that order is the order of every per-robot operation in a step (gripping first,
    then the common physics, then sensing), so results are deterministic.  All robots
    advance together: :meth:`tick` takes one command per robot.
    """

    def __init__(
        self,
        world: World,
        seed: int,
        spawns: Sequence[tuple[str, Pose, str | None]],
        config: SimConfig,
    ) -> None:
        self.world = world
        self.seed = int(seed)
        self.config = cfg = config
        self._dt = cfg.step_seconds / cfg.substeps
        self.step = 0
        self.door_open = {d.room: d.open for d in world.doors}
        self.bots: list[_Bot] = []
        self._build_space(spawns)

        spec = cfg.robot
        self._sensor_angles = np.asarray(spec.sensor_angles, dtype=np.float64)
        self._lights = np.asarray(
            [(lt.at[0], lt.at[1], lt.intensity) for lt in world.lights], dtype=np.float64
        ).reshape(-1, 3)
        self._walls_xy = [(w.a[0], w.a[1], w.b[0], w.b[1]) for w in world.walls]
        self._doors_xy = [(d.a[0], d.a[1], d.b[0], d.b[1]) for d in world.doors]
        self._wall_colour = np.asarray(WALL, dtype=np.float64)
        self._robot_colour = np.asarray(ROBOT_BODY, dtype=np.float64)
        self._door_colours = np.asarray(
            [DOOR_COLOURS[d.colour] for d in world.doors], dtype=np.float64
        ).reshape(-1, 3)
        self._rebuild_door_geometry()

        self._camera = CameraRenderer(cfg.camera_model)
        self._detector = DoorDetector(cfg.camera_model, DOOR_COLOURS, cfg.vision)
        cam = cfg.camera_model
        for bot, (_, pose, belief) in zip(self.bots, spawns, strict=True):
            # A separate generator, used only here, so the bank is a pure function of
            # the robot's seed.
            bank_rng = np.random.default_rng(bot.bank_key)
            bot.noise_bank = bank_rng.standard_normal(
                (_NOISE_BANK_FRAMES, cam.height, cam.width, 3)
            ) * (cam.noise_sd * cfg.noise)
            bot.image = np.zeros((cam.height, cam.width, 3), dtype=np.uint8)
            bot.tracker = RoomTracker(
                world.colour_to_room(),
                corridor=world.corridor,
                dt=cfg.step_seconds,
                robot=spec,
                config=cfg.tracker,
                belief=belief,
            )
            bot.trail = deque(maxlen=cfg.trail_length)
            bot.trail.append((pose.x, pose.y))
        # Everyone is in place before anyone looks: each first percept sees the others.
        for bot in self.bots:
            bot.percept = self._sense(bot, MotorCommand.stop())

    # --- construction -------------------------------------------------------------

    def _build_space(self, spawns: Sequence[tuple[str, Pose, str | None]]) -> None:
        """Create the pymunk space.  Shapes are added in one fixed order (walls, doors,
        each robot with its control body, objects) and never removed except collected
        objects (doors switch by collision filter), which keeps pymunk's internal
        ordering, and so the results, reproducible after a restore."""
        cfg = self.config
        space = pymunk.Space()
        space.iterations = 20
        # A spatial hash is rebuilt from scratch every step, so the order in which it
        # reports contacts depends only on the current state, never on the history
        # (pymunk's default tree keeps history); a restored space then solves alike.
        space.use_spatial_hash(200.0, 1000)
        self._collision_bias = float(space.collision_bias)
        static = space.static_body
        for wall in self.world.walls:
            seg = pymunk.Segment(static, wall.a, wall.b, cfg.wall_radius)
            seg.filter = _WALL_FILTER
            seg.collision_type = _CT_WALL
            seg.friction = 0.3
            space.add(seg)
        self.door_shapes: dict[str, pymunk.Segment] = {}
        for door in self.world.doors:
            seg = pymunk.Segment(static, door.a, door.b, cfg.wall_radius)
            seg.filter = _WALL_FILTER if not self.door_open[door.room] else _OPEN_DOOR_FILTER
            seg.collision_type = _CT_WALL
            seg.friction = 0.3
            space.add(seg)
            self.door_shapes[door.room] = seg

        spec = cfg.robot
        self._bot_by_shape: dict[pymunk.Shape, _Bot] = {}
        for index, (robot_id, pose, _) in enumerate(spawns):
            body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0.0, spec.radius))
            body.position = (pose.x, pose.y)  # spawn: the only time a pose is set
            body.angle = pose.heading  # spawn
            shape = pymunk.Circle(body, spec.radius)
            shape.filter = _ROBOT_FILTER
            shape.collision_type = _CT_ROBOT
            shape.friction = 0.3
            space.add(body, shape)
            # The wheels act through a kinematic "control" body: each sub-step it moves
            # at the velocity the wheels ask for, and velocity-only joints (max_bias 0)
            # drag the robot along with bounded force, so contacts (which are unbounded)
            # win against walls and other robots.  The joints never read the control
            # body's pose, so nothing moves it but that velocity.
            control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            control.position = (pose.x, pose.y)  # spawn: the control body starts on the robot
            control.angle = pose.heading  # spawn
            space.add(control)
            bot = _Bot(robot_id, index, self.seed, body)
            bot.shape = shape
            bot.control = control
            self.bots.append(bot)
            self._bot_by_shape[shape] = bot
        self._joints: list[pymunk.Constraint] = []
        self._grip_joints: list[pymunk.Constraint] = []

        space.on_collision(_CT_ROBOT, _CT_WALL, begin=self._on_bump)
        space.on_collision(_CT_ROBOT, _CT_ROBOT, begin=self._on_robot_contact)
        self.space = space
        self.objects: list[_Object] = []
        for spot in self.world.objects:
            self.add_object(spot.name, spot.at, spot.radius)
        # Names of objects placed later: parcel<n>, n counting on from the world's objects.
        self.next_parcel = len(self.world.objects) + 1

    def add_object(self, name: str, at: tuple[float, float], radius: float) -> _Object:
        """Put a new object disc (mm) on the floor."""
        mass = self.config.object_mass
        body = pymunk.Body(mass, pymunk.moment_for_circle(mass, 0.0, radius))
        body.position = at
        shape = pymunk.Circle(body, radius)
        shape.filter = _OBJECT_FILTER
        shape.friction = 0.5
        self.space.add(body, shape)
        obj = _Object(name, body, shape)
        self.objects.append(obj)
        return obj

    def remove_object(self, obj: _Object) -> None:
        """Take an object out of the office."""
        self.space.remove(obj.body, obj.shape)
        self.objects.remove(obj)

    def _on_bump(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        bot = self._bot_by_shape[arbiter.shapes[0]]
        bot.collisions += 1
        bot.bumped = True

    def _on_robot_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        for shape in arbiter.shapes:
            bot = self._bot_by_shape[shape]
            bot.collisions += 1
            bot.bumped = True

    def _rebuild_door_geometry(self) -> None:
        """Refresh the segment arrays the sensors cast against after a door change."""
        closed = [
            xy
            for xy, d in zip(self._doors_xy, self.world.doors, strict=True)
            if not self.door_open[d.room]
        ]
        self._blockers = Segments.from_points(self._walls_xy + closed)
        self._view = Segments.from_points(self._walls_xy + self._doors_xy)
        door_rows = np.asarray(
            [
                np.asarray(CLOSED_DOOR, dtype=np.float64)
                if not self.door_open[d.room]
                else self._door_colours[i]
                for i, d in enumerate(self.world.doors)
            ],
            dtype=np.float64,
        ).reshape(-1, 3)
        wall_rows = np.broadcast_to(self._wall_colour, (len(self._walls_xy), 3))
        self._view_colours = np.concatenate([wall_rows, door_rows], axis=0)

    # --- the control cycle ----------------------------------------------------------

    def tick(self, commands: Sequence[MotorCommand]) -> list[StepResult]:
        """One control step for every robot: ``commands[i]`` is robot ``i``'s.

        Grippers act first (in robot order: of two robots reaching for one object the
        first gets it), then the shared physics runs once, then every robot senses.
        """
        if len(commands) != len(self.bots):
            raise ValueError(f"need {len(self.bots)} commands, got {len(commands)}")
        grips = [
            self._gripper(bot, cmd.gripper) for bot, cmd in zip(self.bots, commands, strict=True)
        ]
        self.advance(commands)
        results: list[StepResult] = []
        for bot, command, grip in zip(self.bots, commands, grips, strict=True):
            bot.percept = self._sense(bot, command)
            results.append(StepResult(self.step, bot.percept, grip, bot.bumped))
        return results

    def advance(self, commands: Sequence[MotorCommand]) -> None:
        """Only the physics part of a step (wheels, sub-steps); sensors are not read."""
        cfg = self.config
        if len(commands) != len(self.bots):
            raise ValueError(f"need {len(self.bots)} commands, got {len(commands)}")
        drives: list[tuple[_Bot, pymunk.Body, float, float]] = []
        for bot, command in zip(self.bots, commands, strict=True):
            left = min(1.0, max(-1.0, float(command.left)))
            right = min(1.0, max(-1.0, float(command.right)))
            bot.energy += abs(left) + abs(right)
            v, w = cfg.robot.body_velocity(left, right)
            bot.bumped = False
            assert bot.control is not None
            drives.append((bot, bot.control, v, w))
        space = self.space
        dt = self._dt
        self._fresh_joints()
        last = cfg.substeps - 1
        for i in range(cfg.substeps):
            if i == last:
                self._without_position_correction()
            for bot, control, v, w in drives:
                a = bot.body.angle
                control.velocity = (v * math.cos(a), v * math.sin(a))
                control.angular_velocity = w
            space.step(dt)
        space.collision_bias = self._collision_bias
        self._floor_friction()
        self.step += 1
        for bot in self.bots:
            x, y = bot.body.position
            bot.trail.append((float(x), float(y)))

    def _fresh_joints(self) -> None:
        """Replace the drive (and grip) joints with new ones, in one fixed order.

        Joints remember the impulse of their last solve to warm-start the next; new
        joints at every control step mean none of that hidden state crosses a step
        boundary, so a snapshot taken between steps captures everything.
        """
        cfg = self.config
        if self._joints:
            self.space.remove(*self._joints)
        joints: list[pymunk.Constraint] = []
        grips: list[pymunk.Constraint] = []
        for bot in self.bots:
            assert bot.control is not None
            pivot = pymunk.PivotJoint(bot.control, bot.body, (0.0, 0.0), (0.0, 0.0))
            pivot.max_bias = 0.0
            pivot.max_force = cfg.drive_force
            gear = pymunk.GearJoint(bot.control, bot.body, 0.0, 1.0)
            gear.max_bias = 0.0
            gear.max_force = cfg.drive_force * cfg.robot.radius
            joints += [pivot, gear]
            if bot.held is not None and bot.grip_anchor is not None:
                grip = pymunk.PivotJoint(bot.body, bot.held.body, bot.grip_anchor, (0.0, 0.0))
                grip.collide_bodies = False
                joints.append(grip)
                grips.append(grip)
        self.space.add(*joints)
        self._joints = joints
        self._grip_joints = grips

    def _without_position_correction(self) -> None:
        """Switch off overlap correction for the last sub-step of a control step.

        pymunk corrects overlaps with a hidden "bias" velocity that is carried into
        the next sub-step and that no API can read or write.  With correction off in
        the last sub-step, no body carries any across a control-step boundary, so a
        snapshot there is complete.  Overlaps are still corrected in the other
        fifteen sub-steps.
        """
        self.space.collision_bias = 1.0
        for joint in self._grip_joints:
            joint.max_bias = 0.0

    def _floor_friction(self) -> None:
        """Slow sliding objects by the floor's friction over one control step."""
        dv = self.config.floor_deceleration * self.config.step_seconds
        for o in self.objects:
            if o.holder is not None:
                continue
            b = o.body
            vx, vy = b.velocity
            speed = math.hypot(vx, vy)
            if speed > 0.0:
                k = max(0.0, speed - dv) / speed
                b.velocity = (vx * k, vy * k)
            if b.angular_velocity != 0.0:
                b.angular_velocity = b.angular_velocity * 0.5

    # --- sensing ----------------------------------------------------------------------

    def read_ir(self, bot: _Bot) -> FloatArray:
        """Robot ``bot``'s eight IR readings now (0..1023), noise from its own RNG."""
        sx, sy, sdir = self._sensor_frame(bot)
        return self._ir(bot, sx, sy, sdir)

    def _sensor_frame(self, bot: _Bot) -> tuple[FloatArray, FloatArray, FloatArray]:
        body = bot.body
        x, y = body.position
        sdir = body.angle + self._sensor_angles
        r = self.config.robot.radius
        return x + r * np.cos(sdir), y + r * np.sin(sdir), sdir

    def _others(self, bot: _Bot) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Centres (mm) and radii of every other robot's body, as IR and camera see them."""
        others = [b for b in self.bots if b is not bot]
        r = self.config.robot.radius
        return (
            np.asarray([b.body.position.x for b in others], dtype=np.float64),
            np.asarray([b.body.position.y for b in others], dtype=np.float64),
            np.full(len(others), r, dtype=np.float64),
        )

    def _ir(self, bot: _Bot, sx: FloatArray, sy: FloatArray, sdir: FloatArray) -> FloatArray:
        dx = np.cos(sdir)
        dy = np.sin(sdir)
        seg_d, _ = cast_segments(sx, sy, dx, dy, self._blockers)
        seg_d = seg_d - self.config.wall_radius
        # Objects on the floor and other robots reflect the beams; held objects are
        # lifted out of them.
        free = [o for o in self.objects if o.holder is None]
        cx = [o.body.position.x for o in free]
        cy = [o.body.position.y for o in free]
        cr = [o.shape.radius for o in free]
        if len(self.bots) > 1:
            ox, oy, orad = self._others(bot)
            cx += ox.tolist()
            cy += oy.tolist()
            cr += orad.tolist()
        if cx:
            disc_d = cast_discs(sx, sy, dx, dy, np.asarray(cx), np.asarray(cy), np.asarray(cr))
            seg_d = np.minimum(seg_d, disc_d)
        return self.config.ir_model.read(np.maximum(seg_d, 0.0), bot.rng, self.config.noise)

    def _sense(self, bot: _Bot, command: MotorCommand) -> Percept:
        cfg = self.config
        sx, sy, sdir = self._sensor_frame(bot)
        ir = self._ir(bot, sx, sy, sdir)
        if cfg.light:
            # Lamps hang above the robots, so only walls and closed doors shade them.
            ideal = cfg.light_model.ideal(sx, sy, sdir, self._lights, self._blockers)
            light = cfg.light_model.read(ideal, bot.rng, cfg.noise)
            light_t = tuple(light.tolist())
        else:
            light_t = (0.0,) * IR_SENSOR_COUNT
        doors: tuple[DoorSighting, ...] = ()
        if cfg.camera:
            x, y = bot.body.position
            frame = int(bot.rng.integers(_NOISE_BANK_FRAMES)) if cfg.noise > 0 else -1
            discs = self._others(bot) if len(self.bots) > 1 else None
            image = self._camera.render(
                x,
                y,
                bot.body.angle,
                self._view,
                self._view_colours,
                discs=discs,
                disc_colour=self._robot_colour,
            )
            if frame >= 0:
                assert bot.noise_bank is not None
                image = np.clip(image + bot.noise_bank[frame], 0.0, 255.0).astype(np.uint8)
            bot.image = image
            doors = self._detector.detect(image)
        ir_t = tuple(ir.tolist())
        assert bot.tracker is not None
        belief = bot.tracker.update(doors, ir_t, command)
        return Percept(
            ir=ir_t,
            light=light_t,
            doors=doors,
            holding=bot.held is not None,
            object_in_reach=self._in_reach(bot) is not None,
            believed_room=belief,
        )

    # --- gripper ----------------------------------------------------------------------

    def _in_reach(self, bot: _Bot) -> _Object | None:
        """The free object in ``bot``'s gripper reach in front, nearest first, or ``None``."""
        spec = self.config.robot
        body = bot.body
        x, y = body.position
        hx, hy = math.cos(body.angle), math.sin(body.angle)
        best: tuple[float, _Object] | None = None
        for o in self.objects:
            if o.holder is not None:
                continue
            px, py = o.body.position.x - x, o.body.position.y - y
            ahead = px * hx + py * hy
            side = -px * hy + py * hx
            gap = ahead - o.shape.radius - spec.radius
            reachable = -o.shape.radius <= gap <= spec.grip_reach
            if reachable and abs(side) <= spec.grip_half_width and (best is None or gap < best[0]):
                best = (gap, o)
        return best[1] if best else None

    def _gripper(self, bot: _Bot, action: GripperAction) -> bool | None:
        if action == GripperAction.NONE:
            return None
        if action == GripperAction.GRIP:
            if bot.held is not None:
                return False
            target = self._in_reach(bot)
            if target is None:
                return False
            anchor = bot.body.world_to_local(target.body.position)
            self.attach(bot, target, (float(anchor.x), float(anchor.y)))
            return True
        if bot.held is None:
            return False
        self._detach(bot)
        return True

    def attach(self, bot: _Bot, obj: _Object, anchor: tuple[float, float]) -> None:
        """``bot`` holds ``obj`` at ``anchor`` (mm, in the robot's frame)."""
        # The arm lifts the object: it leaves the floor (no floor friction), other
        # objects, other robots and the IR beams, but still meets walls.  The grip
        # joint itself is made with the drive joints each step.
        obj.shape.filter = _HELD_FILTER
        obj.holder = bot
        bot.held = obj
        bot.grip_anchor = anchor

    def _detach(self, bot: _Bot) -> None:
        obj = bot.held
        assert obj is not None
        obj.shape.filter = _OBJECT_FILTER
        obj.holder = None
        bot.held = None
        bot.grip_anchor = None

    # --- doors, parcels and truth ---------------------------------------------------------

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door (takes effect from the next step)."""
        if room not in self.door_open:
            raise KeyError(room)
        if self.door_open[room] == open:
            return
        self.door_open[room] = open
        self.door_shapes[room].filter = _OPEN_DOOR_FILTER if open else _WALL_FILTER
        self._rebuild_door_geometry()

    def place_parcel(self, room: str) -> str:
        """See :meth:`Simulator.place_parcel`."""
        spots = [spot for spot in self.world.objects if spot.room == room]
        if not spots:
            raise ParcelError(f"room {room!r} has no object spot")
        spot = spots[0]
        for obj in self.objects:
            if obj.holder is not None:
                continue
            x, y = obj.body.position
            if math.hypot(x - spot.at[0], y - spot.at[1]) <= PARCEL_SPOT_TOLERANCE:
                return obj.name
        name = f"parcel{self.next_parcel}"
        self.next_parcel += 1
        self.add_object(name, spot.at, spot.radius)
        return name

    def collect(self, object_id: str) -> None:
        """See :meth:`Simulator.collect`."""
        for obj in self.objects:
            if obj.name == object_id:
                break
        else:
            raise ParcelError(f"no object {object_id!r} in the office")
        if obj.holder is not None:
            raise ParcelError(f"object {object_id!r} is in the robot's gripper")
        self.remove_object(obj)

    def pose(self, bot: _Bot) -> Pose:
        """``bot``'s true pose; heading wrapped to [-π, π)."""
        body = bot.body
        heading = (float(body.angle) + math.pi) % (2.0 * math.pi) - math.pi
        return Pose(float(body.position.x), float(body.position.y), heading)

    def ground_truth(self, bot: _Bot) -> GroundTruth:
        """The true state as seen for ``bot`` (its pose and counters, the shared rest)."""
        pose = self.pose(bot)
        objects = tuple(
            ObjectTruth(
                o.name,
                float(o.body.position.x),
                float(o.body.position.y),
                self.world.region_at(o.body.position.x, o.body.position.y),
                o.holder is not None,
            )
            for o in self.objects
        )
        assert bot.tracker is not None
        return GroundTruth(
            step=self.step,
            pose=pose,
            region=self.world.region_at(pose.x, pose.y),
            objects=objects,
            holding=bot.held.name if bot.held else None,
            doors=dict(self.door_open),
            energy=bot.energy,
            collisions=bot.collisions,
            believed_room=bot.tracker.belief,
        )

    # --- snapshot / restore ---------------------------------------------------------------

    def shared_state(self) -> dict[str, Any]:
        """The office's part of a snapshot: step, objects, doors and pymunk's contacts."""
        return {
            "step": self.step,
            "objects": [
                {"name": o.name, "radius": float(o.shape.radius), **_body_state(o.body)}
                for o in self.objects
            ],
            "next_parcel": self.next_parcel,
            "doors": dict(self.door_open),
            "physics": save_contacts(self.space),
        }

    def robot_state(self, bot: _Bot) -> dict[str, Any]:
        """One robot's part of a snapshot (JSON-serialisable)."""
        anchor = list(bot.grip_anchor) if bot.grip_anchor is not None else None
        p = bot.percept
        assert p is not None and bot.tracker is not None
        return {
            "robot": _body_state(bot.body),
            "held": bot.held.name if bot.held else None,
            "grip_anchor": anchor,
            "rng": _jsonable(bot.rng.bit_generator.state),
            "tracker": bot.tracker.state(),
            "energy": bot.energy,
            "collisions": bot.collisions,
            # Display only, so only the recent part travels with the snapshot.
            "trail": [list(xy) for xy in list(bot.trail)[-_SNAPSHOT_TRAIL:]],
            "percept": {
                "ir": list(p.ir),
                "light": list(p.light),
                "doors": [[d.colour, d.bearing, d.width, d.height] for d in p.doors],
                "holding": p.holding,
                "object_in_reach": p.object_in_reach,
                "believed_room": p.believed_room,
            },
        }

    def load(self, shared: Mapping[str, Any], robots: Sequence[Mapping[str, Any]]) -> None:
        """Put a freshly built office (same world, seed, robots, config) into a saved state.

        ``shared`` is :meth:`shared_state`'s dict, ``robots`` one :meth:`robot_state`
        dict per robot in fleet order.
        """
        for room, is_open in shared["doors"].items():
            self.set_door(room, bool(is_open))
        for bot, state in zip(self.bots, robots, strict=True):
            _set_body(bot.body, state["robot"])
        # The world file's objects were built afresh; keep those still in the office and
        # add the placed ones, in the snapshot's order.
        kept = {o["name"] for o in shared["objects"]}
        for obj in [o for o in self.objects if o.name not in kept]:
            self.remove_object(obj)
        by_name = {o.name: o for o in self.objects}
        for obj_state in shared["objects"]:
            name = str(obj_state["name"])
            if name not in by_name:
                x, y = float(obj_state["x"]), float(obj_state["y"])
                by_name[name] = self.add_object(name, (x, y), float(obj_state["radius"]))
            _set_body(by_name[name].body, obj_state)
        order = {str(o["name"]): i for i, o in enumerate(shared["objects"])}
        self.objects.sort(key=lambda o: order[o.name])
        self.next_parcel = int(shared["next_parcel"])
        for bot, state in zip(self.bots, robots, strict=True):
            if state["held"] is not None:
                ax, ay = state["grip_anchor"]
                self.attach(bot, by_name[state["held"]], (float(ax), float(ay)))
        load_contacts(self.space, shared["physics"])
        self.step = int(shared["step"])
        for bot, state in zip(self.bots, robots, strict=True):
            bot.energy = float(state["energy"])
            bot.collisions = int(state["collisions"])
            bot.rng.bit_generator.state = state["rng"]
            assert bot.tracker is not None
            bot.tracker.load_state(state["tracker"])
            bot.trail.clear()
            bot.trail.extend((float(x), float(y)) for x, y in state["trail"])
            p = state["percept"]
            bot.percept = Percept(
                ir=tuple(float(v) for v in p["ir"]),
                light=tuple(float(v) for v in p["light"]),
                doors=tuple(
                    DoorSighting(str(c), float(b), float(w), float(h)) for c, b, w, h in p["doors"]
                ),
                holding=bool(p["holding"]),
                object_in_reach=bool(p["object_in_reach"]),
                believed_room=p["believed_room"],
            )


def resolve_start(world: World, start: str | Pose, tell_start: bool) -> tuple[Pose, str | None]:
    """A start (a named start pose or a :class:`Pose`) as a pose and a starting belief.

    A named start is believed to be in its region when ``tell_start``; a bare pose
    (or ``tell_start=False``) starts not knowing (``None``).
    """
    if isinstance(start, Pose):
        return start, None
    sp: StartPose = world.start(start)
    pose = Pose(sp.x, sp.y, sp.heading)
    return pose, world.region_at(sp.x, sp.y) if tell_start else None


class Simulator:
    """One robot in a running office: physics, robot, sensors, vision and room tracker.

    ``start`` names one of the world's start poses or is a :class:`Pose`.  With
    ``tell_start`` the robot is told where it was put (the tracker starts believing
    the named start's region, as an operator placing the robot would tell it);
    otherwise, and always for a bare :class:`Pose`, it starts not knowing.  The same
    world, seed, config and commands give bit-identical results.

    Built directly, a simulator owns a one-robot office (the world file's ``robots``
    section is not used: the one robot is put at ``start``).  A
    :class:`~app.robot.fleet.Fleet` hands out :class:`~app.robot.fleet.FleetRobot`
    views, which are simulators of one robot in a shared office.
    """

    def __init__(
        self,
        world: World,
        seed: int = 0,
        start: str | Pose = "corridor",
        *,
        config: SimConfig | None = None,
        tell_start: bool = True,
    ) -> None:
        pose, belief = resolve_start(world, start, tell_start)
        office = _Office(world, int(seed), [("r1", pose, belief)], config or SimConfig())
        self._attach_view(office, office.bots[0])

    def _attach_view(self, office: _Office, bot: _Bot) -> None:
        self._office = office
        self._bot = bot
        self.world = office.world
        self.seed = office.seed
        self.config = office.config

    # --- the control cycle ----------------------------------------------------------

    @property
    def robot_id(self) -> str:
        """This robot's id in its office (``"r1"`` for a simulator built directly)."""
        return self._bot.id

    @property
    def tracker(self) -> RoomTracker:
        """The robot's room tracker (replaceable, e.g. to test another belief)."""
        assert self._bot.tracker is not None
        return self._bot.tracker

    @tracker.setter
    def tracker(self, tracker: RoomTracker) -> None:
        self._bot.tracker = tracker

    @property
    def step_count(self) -> int:
        """Steps taken since the start of the run (the office's, shared by its robots)."""
        return self._office.step

    @property
    def trail(self) -> list[tuple[float, float]]:
        """Past robot positions (mm), oldest first, one per step."""
        return list(self._bot.trail)

    def percept(self) -> Percept:
        """The latest percept (from the last step, or the start)."""
        assert self._bot.percept is not None
        return self._bot.percept

    def camera_image(self) -> Image:
        """A copy of the latest camera image (BGR, ``camera_model.height × width × 3``)."""
        assert self._bot.image is not None
        return self._bot.image.copy()

    def _commands(self, command: MotorCommand) -> list[MotorCommand]:
        """``command`` for this robot, a stop for every other robot of the office."""
        return [command if b is self._bot else MotorCommand.stop() for b in self._office.bots]

    def step(self, command: MotorCommand) -> StepResult:
        """Run one control step: act on ``command`` (wheel fractions clipped to [-1, 1],
        then the gripper), advance the physics, read every sensor, update the tracker."""
        return self._office.tick(self._commands(command))[self._bot.index]

    def advance(self, command: MotorCommand) -> None:
        """Only the physics part of a step (wheels, sub-steps); sensors are not read.

        :meth:`step` does this and more; benchmarks call it directly to time physics alone.
        """
        self._office.advance(self._commands(command))

    def read_ir(self) -> FloatArray:
        """The eight IR readings now (0..1023), drawing their noise from the run's RNG."""
        return self._office.read_ir(self._bot)

    # --- doors and truth ----------------------------------------------------------------

    def door_open(self, room: str) -> bool:
        """Whether ``room``'s door is open now; ``KeyError`` for an unknown room."""
        return self._office.door_open[room]

    def doors(self) -> dict[str, bool]:
        """Every room's door state, ``True`` = open."""
        return dict(self._office.door_open)

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door (takes effect from the next step).

        A door closing on the robot pushes it out of the doorway, as physics would.
        """
        self._office.set_door(room, open)

    # --- parcels (world actions: the office's users, not the robot) -----------------------

    def place_parcel(self, room: str) -> str:
        """A user puts a parcel at ``room``'s object spot (under its light); returns its id.

        When a free object already lies at the spot (within
        :data:`PARCEL_SPOT_TOLERANCE`), nothing is added and that object's id is
        returned, so calling this before every pick-up is safe.  New parcels are named
        ``parcel<n>`` with ``n`` counting on from the world file's objects.  Takes
        effect from the next step's sensing.  Raises :class:`ParcelError` for a room
        without an object spot.
        """
        return self._office.place_parcel(room)

    def held_object(self) -> str | None:
        """The id of the object in the gripper (ground truth), or ``None``."""
        held = self._bot.held
        return None if held is None else held.name

    def object_ids(self) -> tuple[str, ...]:
        """The ids of every object in the office, in placement order."""
        return tuple(o.name for o in self._office.objects)

    def collect(self, object_id: str) -> None:
        """The recipient takes object ``object_id`` away: it leaves the world.

        Raises :class:`ParcelError` when there is no such object or a robot holds it.
        """
        self._office.collect(object_id)

    def pose(self) -> Pose:
        """The robot's true pose (ground truth); heading wrapped to [-π, π)."""
        return self._office.pose(self._bot)

    def ground_truth(self) -> GroundTruth:
        """The true state for display and metrics."""
        return self._office.ground_truth(self._bot)

    # --- snapshot / restore ---------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The complete state as a JSON-serialisable dict (see :meth:`restore`)."""
        office = self._office
        if len(office.bots) != 1:
            raise ValueError("a robot of a fleet is saved with its fleet (Fleet.snapshot)")
        return {
            "format": SNAPSHOT_FORMAT,
            "world": self.world.name,
            "seed": self.seed,
            **office.shared_state(),
            **office.robot_state(self._bot),
        }

    @classmethod
    def restore(
        cls, world: World, snap: Mapping[str, Any], *, config: SimConfig | None = None
    ) -> Simulator:
        """A simulator in the state ``snap`` was taken in (same world and config).

        Stepping the restored simulator gives exactly what stepping the original would
        have.  Raises ``ValueError`` for a snapshot of another format or world.
        """
        check_snapshot(world, snap, SNAPSHOT_FORMAT)
        r = snap["robot"]
        sim = cls(world, int(snap["seed"]), Pose(r["x"], r["y"], r["angle"]), config=config)
        sim._office.load(snap, [snap])
        return sim


def check_snapshot(world: World, snap: Mapping[str, Any], expected_format: object) -> None:
    """Raise ``ValueError`` unless ``snap`` has ``expected_format`` and is of ``world``."""
    if snap.get("format") != expected_format:
        raise ValueError(f"unknown snapshot format {snap.get('format')!r}")
    if snap.get("world") != world.name:
        raise ValueError(f"snapshot is of world {snap.get('world')!r}, not {world.name!r}")


def _body_state(b: pymunk.Body) -> dict[str, float]:
    return {
        "x": float(b.position.x),
        "y": float(b.position.y),
        "angle": float(b.angle),
        "vx": float(b.velocity.x),
        "vy": float(b.velocity.y),
        "w": float(b.angular_velocity),
    }


def _set_body(body: pymunk.Body, state: Mapping[str, float]) -> None:
    body.position = (float(state["x"]), float(state["y"]))
    body.angle = float(state["angle"])
    body.velocity = (float(state["vx"]), float(state["vy"]))
    body.angular_velocity = float(state["w"])


def _jsonable(value: Any) -> Any:
    """numpy's bit-generator state as plain dicts and ints."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.integer):
        return int(value)
    return value
