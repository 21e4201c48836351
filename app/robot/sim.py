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

Units: mm, mm/s, radians, grams; time in seconds for physics, steps for everything
the robot's software sees.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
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
from app.robot.colours import CLOSED_DOOR, DOOR_COLOURS, WALL
from app.robot.khepera import KHEPERA_II, RobotSpec
from app.robot.localisation import RoomTracker, TrackerConfig
from app.robot.physics_state import load_contacts, save_contacts
from app.robot.sensors import FloatArray, IrModel, LightModel, Segments, cast_discs, cast_segments
from app.robot.vision import DoorDetector, VisionConfig
from app.robot.world import StartPose, World

SNAPSHOT_FORMAT = 2
"""Version of the :meth:`Simulator.snapshot` dictionary layout."""

# Collision categories (bit masks).  A held object is lifted clear of the floor, so
# it meets only walls and closed doors; an open door meets nothing.
_CAT_WALL = 0b0001
_CAT_ROBOT = 0b0010
_CAT_OBJECT = 0b0100
_CAT_HELD = 0b1000
_ALL = 0b1111
_CT_ROBOT = 1
_CT_WALL = 2

_WALL_FILTER = pymunk.ShapeFilter(categories=_CAT_WALL, mask=_ALL)
_OPEN_DOOR_FILTER = pymunk.ShapeFilter(categories=0, mask=0)
_ROBOT_FILTER = pymunk.ShapeFilter(categories=_CAT_ROBOT, mask=_CAT_WALL | _CAT_OBJECT)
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
    or closed door.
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
    robot hit a wall or closed door during this step.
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


class ParcelError(ValueError):
    """A parcel action that cannot be done: unknown room or object, or the robot holds it."""


class Simulator:
    """A running office: physics, robot, sensors, vision and room tracker.

    ``start`` names one of the world's start poses or is a :class:`Pose`.  With
    ``tell_start`` the robot is told where it was put (the tracker starts believing
    the named start's region, as an operator placing the robot would tell it);
    otherwise, and always for a bare :class:`Pose`, it starts not knowing.  The same
    world, seed, config and commands give bit-identical results.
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
        self.world = world
        self.seed = int(seed)
        self.config = config or SimConfig()
        cfg = self.config
        self._rng = np.random.default_rng(self.seed)
        self._dt = cfg.step_seconds / cfg.substeps
        self._step = 0
        self._energy = 0.0
        self._collisions = 0
        self._bumped = False
        self._door_open = {d.room: d.open for d in world.doors}

        if isinstance(start, Pose):
            pose = start
            belief = None
        else:
            sp: StartPose = world.start(start)
            pose = Pose(sp.x, sp.y, sp.heading)
            belief = world.region_at(sp.x, sp.y) if tell_start else None

        self._build_space(pose)
        self._held: _Object | None = None
        self._grip_anchor: tuple[float, float] | None = None

        spec = cfg.robot
        self._sensor_angles = np.asarray(spec.sensor_angles, dtype=np.float64)
        self._lights = np.asarray(
            [(lt.at[0], lt.at[1], lt.intensity) for lt in world.lights], dtype=np.float64
        ).reshape(-1, 3)
        self._walls_xy = [(w.a[0], w.a[1], w.b[0], w.b[1]) for w in world.walls]
        self._doors_xy = [(d.a[0], d.a[1], d.b[0], d.b[1]) for d in world.doors]
        self._wall_colour = np.asarray(WALL, dtype=np.float64)
        self._door_colours = np.asarray(
            [DOOR_COLOURS[d.colour] for d in world.doors], dtype=np.float64
        ).reshape(-1, 3)
        self._rebuild_door_geometry()

        self._camera = CameraRenderer(cfg.camera_model)
        self._detector = DoorDetector(cfg.camera_model, DOOR_COLOURS, cfg.vision)
        cam = cfg.camera_model
        # A separate generator, used only here, so the bank is a pure function of the seed.
        bank_rng = np.random.default_rng([self.seed, 0x43414D])
        self._noise_bank = bank_rng.standard_normal(
            (_NOISE_BANK_FRAMES, cam.height, cam.width, 3)
        ) * (cam.noise_sd * cfg.noise)
        self._image: Image = np.zeros((cam.height, cam.width, 3), dtype=np.uint8)

        self.tracker = RoomTracker(
            world.colour_to_room(),
            corridor=world.corridor,
            dt=cfg.step_seconds,
            robot=spec,
            config=cfg.tracker,
            belief=belief,
        )
        self._trail: deque[tuple[float, float]] = deque(maxlen=cfg.trail_length)
        self._trail.append((pose.x, pose.y))
        self._percept = self._sense(MotorCommand.stop())

    # --- construction -------------------------------------------------------------

    def _build_space(self, pose: Pose) -> None:
        """Create the pymunk space.  Shapes are added in one fixed order and never
        removed (doors switch by collision filter), which keeps pymunk's internal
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
        self._door_shapes: dict[str, pymunk.Segment] = {}
        for door in self.world.doors:
            seg = pymunk.Segment(static, door.a, door.b, cfg.wall_radius)
            seg.filter = _WALL_FILTER if not self._door_open[door.room] else _OPEN_DOOR_FILTER
            seg.collision_type = _CT_WALL
            seg.friction = 0.3
            space.add(seg)
            self._door_shapes[door.room] = seg

        spec = cfg.robot
        body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0.0, spec.radius))
        body.position = (pose.x, pose.y)
        body.angle = pose.heading
        shape = pymunk.Circle(body, spec.radius)
        shape.filter = _ROBOT_FILTER
        shape.collision_type = _CT_ROBOT
        shape.friction = 0.3
        space.add(body, shape)
        self._robot = body

        # The wheels act through a kinematic "control" body: each sub-step it moves at
        # the velocity the wheels ask for, and velocity-only joints drag the robot along
        # with bounded force, so contacts (which are unbounded) win against walls.
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = (pose.x, pose.y)
        control.angle = pose.heading
        space.add(control)
        self._control = control
        self._joints: list[pymunk.Constraint] = []

        space.on_collision(_CT_ROBOT, _CT_WALL, begin=self._on_bump)
        self._space = space
        self._objects: list[_Object] = []
        for spot in self.world.objects:
            self._add_object(spot.name, spot.at, spot.radius)
        # Names of objects placed later: parcel<n>, n counting on from the world's objects.
        self._next_parcel = len(self.world.objects) + 1

    def _add_object(self, name: str, at: tuple[float, float], radius: float) -> _Object:
        mass = self.config.object_mass
        body = pymunk.Body(mass, pymunk.moment_for_circle(mass, 0.0, radius))
        body.position = at
        shape = pymunk.Circle(body, radius)
        shape.filter = _OBJECT_FILTER
        shape.friction = 0.5
        self._space.add(body, shape)
        obj = _Object(name, body, shape)
        self._objects.append(obj)
        return obj

    def _on_bump(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        self._collisions += 1
        self._bumped = True

    def _rebuild_door_geometry(self) -> None:
        """Refresh the segment arrays the sensors cast against after a door change."""
        closed = [
            xy
            for xy, d in zip(self._doors_xy, self.world.doors, strict=True)
            if not self._door_open[d.room]
        ]
        self._blockers = Segments.from_points(self._walls_xy + closed)
        self._view = Segments.from_points(self._walls_xy + self._doors_xy)
        door_rows = np.asarray(
            [
                np.asarray(CLOSED_DOOR, dtype=np.float64)
                if not self._door_open[d.room]
                else self._door_colours[i]
                for i, d in enumerate(self.world.doors)
            ],
            dtype=np.float64,
        ).reshape(-1, 3)
        wall_rows = np.broadcast_to(self._wall_colour, (len(self._walls_xy), 3))
        self._view_colours = np.concatenate([wall_rows, door_rows], axis=0)

    # --- the control cycle ----------------------------------------------------------

    @property
    def step_count(self) -> int:
        """Steps taken since the start of the run."""
        return self._step

    @property
    def trail(self) -> list[tuple[float, float]]:
        """Past robot positions (mm), oldest first, one per step."""
        return list(self._trail)

    def percept(self) -> Percept:
        """The latest percept (from the last step, or the start)."""
        return self._percept

    def camera_image(self) -> Image:
        """A copy of the latest camera image (BGR, ``camera_model.height × width × 3``)."""
        return self._image.copy()

    def step(self, command: MotorCommand) -> StepResult:
        """Run one control step: act on ``command`` (wheel fractions clipped to [-1, 1],
        then the gripper), advance the physics, read every sensor, update the tracker."""
        grip = self._gripper(command.gripper)
        self.advance(command)
        self._percept = self._sense(command)
        return StepResult(self._step, self._percept, grip, self._bumped)

    def advance(self, command: MotorCommand) -> None:
        """Only the physics part of a step (wheels, sub-steps); sensors are not read.

        :meth:`step` calls this; benchmarks call it directly to time physics alone.
        """
        cfg = self.config
        left = min(1.0, max(-1.0, float(command.left)))
        right = min(1.0, max(-1.0, float(command.right)))
        self._energy += abs(left) + abs(right)
        v, w = cfg.robot.body_velocity(left, right)
        body = self._robot
        control = self._control
        space = self._space
        dt = self._dt
        self._bumped = False
        self._fresh_joints()
        control.position = body.position
        control.angle = body.angle
        last = cfg.substeps - 1
        for i in range(cfg.substeps):
            if i == last:
                self._without_position_correction()
            a = body.angle
            control.velocity = (v * math.cos(a), v * math.sin(a))
            control.angular_velocity = w
            space.step(dt)
        space.collision_bias = self._collision_bias
        self._floor_friction()
        self._step += 1
        x, y = body.position
        self._trail.append((float(x), float(y)))

    def _fresh_joints(self) -> None:
        """Replace the drive (and grip) joints with new ones, in one fixed order.

        Joints remember the impulse of their last solve to warm-start the next; new
        joints at every control step mean none of that hidden state crosses a step
        boundary, so a snapshot taken between steps captures everything.
        """
        cfg = self.config
        if self._joints:
            self._space.remove(*self._joints)
        pivot = pymunk.PivotJoint(self._control, self._robot, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0
        pivot.max_force = cfg.drive_force
        gear = pymunk.GearJoint(self._control, self._robot, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = cfg.drive_force * cfg.robot.radius
        joints: list[pymunk.Constraint] = [pivot, gear]
        if self._held is not None and self._grip_anchor is not None:
            grip = pymunk.PivotJoint(self._robot, self._held.body, self._grip_anchor, (0.0, 0.0))
            grip.collide_bodies = False
            joints.append(grip)
        self._space.add(*joints)
        self._joints = joints

    def _without_position_correction(self) -> None:
        """Switch off overlap correction for the last sub-step of a control step.

        pymunk corrects overlaps with a hidden "bias" velocity that is carried into
        the next sub-step and that no API can read or write.  With correction off in
        the last sub-step, no body carries any across a control-step boundary, so a
        snapshot there is complete.  Overlaps are still corrected in the other
        fifteen sub-steps.
        """
        self._space.collision_bias = 1.0
        for joint in self._joints[2:]:
            joint.max_bias = 0.0

    def _floor_friction(self) -> None:
        """Slow sliding objects by the floor's friction over one control step."""
        dv = self.config.floor_deceleration * self.config.step_seconds
        for o in self._objects:
            if o is self._held:
                continue
            b = o.body
            vx, vy = b.velocity
            speed = math.hypot(vx, vy)
            if speed > 0.0:
                k = max(0.0, speed - dv) / speed
                b.velocity = (vx * k, vy * k)
            if b.angular_velocity != 0.0:
                b.angular_velocity = b.angular_velocity * 0.5

    def read_ir(self) -> FloatArray:
        """The eight IR readings now (0..1023), drawing their noise from the run's RNG."""
        sx, sy, sdir = self._sensor_frame()
        return self._ir(sx, sy, sdir)

    def _sensor_frame(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        body = self._robot
        x, y = body.position
        sdir = body.angle + self._sensor_angles
        r = self.config.robot.radius
        return x + r * np.cos(sdir), y + r * np.sin(sdir), sdir

    def _ir(self, sx: FloatArray, sy: FloatArray, sdir: FloatArray) -> FloatArray:
        dx = np.cos(sdir)
        dy = np.sin(sdir)
        seg_d, _ = cast_segments(sx, sy, dx, dy, self._blockers)
        seg_d = seg_d - self.config.wall_radius
        free = [o for o in self._objects if o is not self._held]
        if free:
            cx = np.asarray([o.body.position.x for o in free])
            cy = np.asarray([o.body.position.y for o in free])
            cr = np.asarray([o.shape.radius for o in free])
            disc_d = cast_discs(sx, sy, dx, dy, cx, cy, cr)
            seg_d = np.minimum(seg_d, disc_d)
        return self.config.ir_model.read(np.maximum(seg_d, 0.0), self._rng, self.config.noise)

    def _sense(self, command: MotorCommand) -> Percept:
        cfg = self.config
        sx, sy, sdir = self._sensor_frame()
        ir = self._ir(sx, sy, sdir)
        if cfg.light:
            ideal = cfg.light_model.ideal(sx, sy, sdir, self._lights, self._blockers)
            light = cfg.light_model.read(ideal, self._rng, cfg.noise)
            light_t = tuple(light.tolist())
        else:
            light_t = (0.0,) * IR_SENSOR_COUNT
        doors: tuple[DoorSighting, ...] = ()
        if cfg.camera:
            x, y = self._robot.position
            frame = int(self._rng.integers(_NOISE_BANK_FRAMES)) if cfg.noise > 0 else -1
            self._image = self._camera.render(
                x, y, self._robot.angle, self._view, self._view_colours
            )
            if frame >= 0:
                self._image = np.clip(self._image + self._noise_bank[frame], 0.0, 255.0).astype(
                    np.uint8
                )
            doors = self._detector.detect(self._image)
        ir_t = tuple(ir.tolist())
        belief = self.tracker.update(doors, ir_t, command)
        return Percept(
            ir=ir_t,
            light=light_t,
            doors=doors,
            holding=self._held is not None,
            object_in_reach=self._in_reach() is not None,
            believed_room=belief,
        )

    # --- gripper ----------------------------------------------------------------------

    def _in_reach(self) -> _Object | None:
        """The free object in the gripper's reach in front, nearest first, or ``None``."""
        spec = self.config.robot
        body = self._robot
        x, y = body.position
        hx, hy = math.cos(body.angle), math.sin(body.angle)
        best: tuple[float, _Object] | None = None
        for o in self._objects:
            if o is self._held:
                continue
            px, py = o.body.position.x - x, o.body.position.y - y
            ahead = px * hx + py * hy
            side = -px * hy + py * hx
            gap = ahead - o.shape.radius - spec.radius
            reachable = -o.shape.radius <= gap <= spec.grip_reach
            if reachable and abs(side) <= spec.grip_half_width and (best is None or gap < best[0]):
                best = (gap, o)
        return best[1] if best else None

    def _gripper(self, action: GripperAction) -> bool | None:
        if action == GripperAction.NONE:
            return None
        if action == GripperAction.GRIP:
            if self._held is not None:
                return False
            target = self._in_reach()
            if target is None:
                return False
            anchor = self._robot.world_to_local(target.body.position)
            self._attach(target, (float(anchor.x), float(anchor.y)))
            return True
        if self._held is None:
            return False
        self._detach()
        return True

    def _attach(self, obj: _Object, anchor: tuple[float, float]) -> None:
        # The arm lifts the object: it leaves the floor (no floor friction), other
        # objects and the IR beams, but still meets walls.  The grip joint itself is
        # made with the drive joints each step.
        obj.shape.filter = _HELD_FILTER
        self._held = obj
        self._grip_anchor = anchor

    def _detach(self) -> None:
        obj = self._held
        assert obj is not None
        obj.shape.filter = _OBJECT_FILTER
        self._held = None
        self._grip_anchor = None

    # --- doors and truth ----------------------------------------------------------------

    def door_open(self, room: str) -> bool:
        """Whether ``room``'s door is open now; ``KeyError`` for an unknown room."""
        return self._door_open[room]

    def doors(self) -> dict[str, bool]:
        """Every room's door state, ``True`` = open."""
        return dict(self._door_open)

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door (takes effect from the next step).

        A door closing on the robot pushes it out of the doorway, as physics would.
        """
        if room not in self._door_open:
            raise KeyError(room)
        if self._door_open[room] == open:
            return
        self._door_open[room] = open
        self._door_shapes[room].filter = _OPEN_DOOR_FILTER if open else _WALL_FILTER
        self._rebuild_door_geometry()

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
        spots = [spot for spot in self.world.objects if spot.room == room]
        if not spots:
            raise ParcelError(f"room {room!r} has no object spot")
        spot = spots[0]
        for obj in self._objects:
            if obj is self._held:
                continue
            x, y = obj.body.position
            if math.hypot(x - spot.at[0], y - spot.at[1]) <= PARCEL_SPOT_TOLERANCE:
                return obj.name
        name = f"parcel{self._next_parcel}"
        self._next_parcel += 1
        self._add_object(name, spot.at, spot.radius)
        return name

    def held_object(self) -> str | None:
        """The id of the object in the gripper (ground truth), or ``None``."""
        return None if self._held is None else self._held.name

    def object_ids(self) -> tuple[str, ...]:
        """The ids of every object in the office, in placement order."""
        return tuple(o.name for o in self._objects)

    def collect(self, object_id: str) -> None:
        """The recipient takes object ``object_id`` away: it leaves the world.

        Raises :class:`ParcelError` when there is no such object or the robot holds it.
        """
        for obj in self._objects:
            if obj.name == object_id:
                break
        else:
            raise ParcelError(f"no object {object_id!r} in the office")
        if obj is self._held:
            raise ParcelError(f"object {object_id!r} is in the robot's gripper")
        self._space.remove(obj.body, obj.shape)
        self._objects.remove(obj)

    def pose(self) -> Pose:
        """The robot's true pose (ground truth); heading wrapped to [-π, π)."""
        body = self._robot
        heading = (float(body.angle) + math.pi) % (2.0 * math.pi) - math.pi
        return Pose(float(body.position.x), float(body.position.y), heading)

    def ground_truth(self) -> GroundTruth:
        """The true state for display and metrics."""
        pose = self.pose()
        objects = tuple(
            ObjectTruth(
                o.name,
                float(o.body.position.x),
                float(o.body.position.y),
                self.world.region_at(o.body.position.x, o.body.position.y),
                o is self._held,
            )
            for o in self._objects
        )
        return GroundTruth(
            step=self._step,
            pose=pose,
            region=self.world.region_at(pose.x, pose.y),
            objects=objects,
            holding=self._held.name if self._held else None,
            doors=dict(self._door_open),
            energy=self._energy,
            collisions=self._collisions,
            believed_room=self.tracker.belief,
        )

    # --- snapshot / restore ---------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The complete state as a JSON-serialisable dict (see :meth:`restore`)."""

        def body_state(b: pymunk.Body) -> dict[str, float]:
            return {
                "x": float(b.position.x),
                "y": float(b.position.y),
                "angle": float(b.angle),
                "vx": float(b.velocity.x),
                "vy": float(b.velocity.y),
                "w": float(b.angular_velocity),
            }

        anchor = list(self._grip_anchor) if self._grip_anchor is not None else None
        p = self._percept
        return {
            "format": SNAPSHOT_FORMAT,
            "world": self.world.name,
            "seed": self.seed,
            "step": self._step,
            "robot": body_state(self._robot),
            "objects": [
                {"name": o.name, "radius": float(o.shape.radius), **body_state(o.body)}
                for o in self._objects
            ],
            "next_parcel": self._next_parcel,
            "held": self._held.name if self._held else None,
            "grip_anchor": anchor,
            "doors": dict(self._door_open),
            "rng": _jsonable(self._rng.bit_generator.state),
            "tracker": self.tracker.state(),
            "energy": self._energy,
            "collisions": self._collisions,
            # Display only, so only the recent part travels with the snapshot.
            "trail": [list(xy) for xy in list(self._trail)[-_SNAPSHOT_TRAIL:]],
            "physics": save_contacts(self._space),
            "percept": {
                "ir": list(p.ir),
                "light": list(p.light),
                "doors": [[d.colour, d.bearing, d.width, d.height] for d in p.doors],
                "holding": p.holding,
                "object_in_reach": p.object_in_reach,
                "believed_room": p.believed_room,
            },
        }

    @classmethod
    def restore(
        cls, world: World, snap: Mapping[str, Any], *, config: SimConfig | None = None
    ) -> Simulator:
        """A simulator in the state ``snap`` was taken in (same world and config).

        Stepping the restored simulator gives exactly what stepping the original would
        have.  Raises ``ValueError`` for a snapshot of another format or world.
        """
        if snap.get("format") != SNAPSHOT_FORMAT:
            raise ValueError(f"unknown snapshot format {snap.get('format')!r}")
        if snap.get("world") != world.name:
            raise ValueError(f"snapshot is of world {snap.get('world')!r}, not {world.name!r}")
        r = snap["robot"]
        sim = cls(world, int(snap["seed"]), Pose(r["x"], r["y"], r["angle"]), config=config)
        for room, is_open in snap["doors"].items():
            sim.set_door(room, bool(is_open))
        _set_body(sim._robot, r)
        # The world file's objects were built afresh; keep those still in the office and
        # add the placed ones, in the snapshot's order.
        kept = {o["name"] for o in snap["objects"]}
        for obj in [o for o in sim._objects if o.name not in kept]:
            sim._space.remove(obj.body, obj.shape)
            sim._objects.remove(obj)
        by_name = {o.name: o for o in sim._objects}
        for state in snap["objects"]:
            name = str(state["name"])
            if name not in by_name:
                x, y = float(state["x"]), float(state["y"])
                by_name[name] = sim._add_object(name, (x, y), float(state["radius"]))
            _set_body(by_name[name].body, state)
        order = {str(state["name"]): i for i, state in enumerate(snap["objects"])}
        sim._objects.sort(key=lambda o: order[o.name])
        sim._next_parcel = int(snap["next_parcel"])
        if snap["held"] is not None:
            ax, ay = snap["grip_anchor"]
            sim._attach(by_name[snap["held"]], (float(ax), float(ay)))
        load_contacts(sim._space, snap["physics"])
        sim._step = int(snap["step"])
        sim._energy = float(snap["energy"])
        sim._collisions = int(snap["collisions"])
        sim._rng.bit_generator.state = snap["rng"]
        sim.tracker.load_state(snap["tracker"])
        sim._trail.clear()
        sim._trail.extend((float(x), float(y)) for x, y in snap["trail"])
        p = snap["percept"]
        sim._percept = Percept(
            ir=tuple(float(v) for v in p["ir"]),
            light=tuple(float(v) for v in p["light"]),
            doors=tuple(
                DoorSighting(str(c), float(b), float(w), float(h)) for c, b, w, h in p["doors"]
            ),
            holding=bool(p["holding"]),
            object_in_reach=bool(p["object_in_reach"]),
            believed_room=p["believed_room"],
        )
        return sim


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
