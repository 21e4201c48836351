"""The office's physics: one pymunk space with its walls, doors, objects and robots.

Motion is physical.  The wheels act through a kinematic control body per robot that
moves at the velocity the wheel speeds ask for; velocity-only joints with a bounded
force drag the robot along (the scheme of pymunk's top-down examples), and pymunk
resolves contacts, so a wall stops the robot however it is commanded and the robot
cannot slide sideways.  Objects are dynamic discs that the floor's friction slows
after each control step; a gripped object hangs from its robot by a pivot joint.
Positions are only ever written at spawn and on restore.

Exact snapshots: everything pymunk carries from one control step to the next is either
saved (bodies, cached contacts, see :mod:`app.robot.physics_state`) or deliberately
absent at step boundaries: the joints live only inside :meth:`OfficePhysics.advance`
(made at its start, freed at its end), the last sub-step carries no overlap
correction, and a spatial hash rather than a tree (whose order depends on history)
finds the contacts.

The sub-step loop is the simulator's hottest code, so it talks to Chipmunk (pymunk's
engine) through the same C functions pymunk's own properties call, without the
Python wrappers around them: identical arithmetic, a fraction of the cost.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import lib

from app.core.percept import GripperAction, MotorCommand
from app.robot.sensors import FloatArray
from app.robot.types import PARCEL_SPOT_TOLERANCE, ParcelError, Pose, SimConfig
from app.robot.world import World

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


def body_xy(body: pymunk.Body) -> tuple[float, float]:
    """A body's position (mm), read straight from Chipmunk (what ``body.position`` reads)."""
    p = lib.cpBodyGetPosition(body._body)
    return float(p.x), float(p.y)


def body_angle(body: pymunk.Body) -> float:
    """A body's angle (radians), read straight from Chipmunk (what ``body.angle`` reads)."""
    return float(lib.cpBodyGetAngle(body._body))


_BESIDE_SPOT = ((0.0, 0.0), (2.5, 0.0), (-2.5, 0.0), (0.0, 2.5), (0.0, -2.5))
"""Where a parcel goes when the spot is taken: offsets in radii of the spot's parcel."""


@dataclass(slots=True)
class SimObject:
    """An object disc in the office (a parcel)."""

    name: str
    body: pymunk.Body
    shape: pymunk.Circle
    radius: float
    """The disc's radius (mm), as its shape has it."""
    holder: PhysicalRobot | None = None
    """The robot whose gripper holds the object, or ``None`` when it lies on the floor."""
    claim: str | None = None
    """The delivery the parcel was put down for (``None``: anyone's)."""


class PhysicalRobot:
    """One robot's physical side: body, drive, gripper and counters (ground truth)."""

    def __init__(self, robot_id: str, index: int, body: pymunk.Body, shape: pymunk.Circle) -> None:
        self.id = robot_id
        self.index = index
        self.body = body
        self.shape = shape
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.held: SimObject | None = None
        self.grip_anchor: tuple[float, float] | None = None
        self.energy = 0.0
        self.collisions = 0
        self.bumped = False
        self.trail: deque[tuple[float, float]] = deque()

    def pose(self) -> Pose:
        """The true pose; heading wrapped to [-π, π)."""
        x, y = body_xy(self.body)
        heading = (body_angle(self.body) + math.pi) % (2.0 * math.pi) - math.pi
        return Pose(x, y, heading)


class OfficePhysics:
    """The pymunk space of one office and everything in it.

    Shapes are added in one fixed order (walls, doors, each robot with its control
    body, objects) and never removed except collected objects (doors switch by
    collision filter), which keeps pymunk's internal ordering, and so the results,
    reproducible after a restore.  Robots act in the order of ``spawns``.
    """

    def __init__(self, world: World, spawns: Sequence[tuple[str, Pose]], config: SimConfig) -> None:
        self.world = world
        self.config = cfg = config
        self._dt = cfg.step_seconds / cfg.substeps
        self.step = 0
        self.door_open = {d.room: d.open for d in world.doors}
        space = pymunk.Space()
        space.iterations = cfg.solver_iterations
        # A spatial hash is rebuilt from scratch every step, so the order in which it
        # reports contacts depends only on the current state, never on the history
        # (pymunk's default tree keeps history); a restored space then solves alike.
        space.use_spatial_hash(cfg.hash_cell, cfg.hash_cells)
        self._collision_bias = float(space.collision_bias)
        static = space.static_body
        for wall in world.walls:
            seg = pymunk.Segment(static, wall.a, wall.b, cfg.wall_radius)
            seg.filter = _WALL_FILTER
            seg.collision_type = _CT_WALL
            seg.friction = 0.3
            space.add(seg)
        self.door_shapes: dict[str, pymunk.Segment] = {}
        for door in world.doors:
            seg = pymunk.Segment(static, door.a, door.b, cfg.wall_radius)
            seg.filter = _WALL_FILTER if not self.door_open[door.room] else _OPEN_DOOR_FILTER
            seg.collision_type = _CT_WALL
            seg.friction = 0.3
            space.add(seg)
            self.door_shapes[door.room] = seg

        spec = cfg.robot
        self.robots: list[PhysicalRobot] = []
        self._robot_by_shape: dict[pymunk.Shape, PhysicalRobot] = {}
        for index, (robot_id, pose) in enumerate(spawns):
            body = pymunk.Body(spec.mass, pymunk.moment_for_circle(spec.mass, 0.0, spec.radius))
            body.position = (pose.x, pose.y)  # spawn: the only time a pose is set
            body.angle = pose.heading  # spawn
            shape = pymunk.Circle(body, spec.radius)
            shape.filter = _ROBOT_FILTER
            shape.collision_type = _CT_ROBOT
            shape.friction = 0.3
            space.add(body, shape)
            robot = PhysicalRobot(robot_id, index, body, shape)
            # The wheels act through a kinematic "control" body: each sub-step it moves
            # at the velocity the wheels ask for, and velocity-only joints (max_bias 0)
            # drag the robot along with bounded force, so contacts (which are unbounded)
            # win against walls and other robots.  The joints never read the control
            # body's pose, so nothing moves it but that velocity.
            robot.control.position = (pose.x, pose.y)  # spawn: starts on the robot
            robot.control.angle = pose.heading  # spawn
            space.add(robot.control)
            robot.trail = deque(maxlen=cfg.trail_length)
            robot.trail.append((pose.x, pose.y))
            self.robots.append(robot)
            self._robot_by_shape[shape] = robot

        space.on_collision(_CT_ROBOT, _CT_WALL, begin=self._on_bump)
        space.on_collision(_CT_ROBOT, _CT_ROBOT, begin=self._on_robot_contact)
        self.space = space
        self.objects: list[SimObject] = []
        for spot in world.objects:
            self.add_object(spot.name, spot.at, spot.radius)
        # Names of objects placed later: parcel<n>, n counting on from the world's objects.
        self.next_parcel = len(world.objects) + 1

    # --- objects -----------------------------------------------------------------------

    def add_object(self, name: str, at: tuple[float, float], radius: float) -> SimObject:
        """Put a new object disc (mm) on the floor."""
        mass = self.config.object_mass
        body = pymunk.Body(mass, pymunk.moment_for_circle(mass, 0.0, radius))
        # Where the new parcel's own body starts (set-up of an object, never a robot:
        # robots move by wheel speeds only, and an object moves only when pushed).
        body.position = at
        shape = pymunk.Circle(body, radius)
        shape.filter = _OBJECT_FILTER
        shape.friction = 0.5
        self.space.add(body, shape)
        obj = SimObject(name, body, shape, float(shape.radius))
        self.objects.append(obj)
        return obj

    def remove_object(self, obj: SimObject) -> None:
        """Take an object out of the office."""
        self.space.remove(obj.body, obj.shape)
        self.objects.remove(obj)

    def object_named(self, name: str) -> SimObject | None:
        """The object called ``name``, or ``None``."""
        return next((o for o in self.objects if o.name == name), None)

    def free_discs(self) -> list[tuple[float, float, float]]:
        """``(x, y, radius)`` of every object lying on the floor (not held), in order."""
        out = []
        for o in self.objects:
            if o.holder is None:
                x, y = body_xy(o.body)
                out.append((x, y, o.radius))
        return out

    def _on_bump(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        robot = self._robot_by_shape[arbiter.shapes[0]]
        robot.collisions += 1
        robot.bumped = True

    def _on_robot_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        for shape in arbiter.shapes:
            robot = self._robot_by_shape[shape]
            robot.collisions += 1
            robot.bumped = True

    # --- the control step ---------------------------------------------------------------

    def advance(self, commands: Sequence[MotorCommand]) -> None:
        """The physics of one control step: ``commands[i]`` drives robot ``i``'s wheels.

        Wheel fractions are clipped to [-1, 1] and counted as energy; then the fixed
        sub-steps run with fresh drive (and grip) joints, which are freed again at the
        end, so no solver state outlives the step.
        """
        cfg = self.config
        if len(commands) != len(self.robots):
            raise ValueError(f"need {len(self.robots)} commands, got {len(commands)}")
        drives: list[tuple[Any, Any, float, float]] = []
        for robot, command in zip(self.robots, commands, strict=True):
            left = min(1.0, max(-1.0, float(command.left)))
            right = min(1.0, max(-1.0, float(command.right)))
            robot.energy += abs(left) + abs(right)
            v, w = cfg.robot.body_velocity(left, right)
            robot.bumped = False
            drives.append((robot.body._body, robot.control._body, v, w))
        space = self.space
        raw_space = space._space
        dt = self._dt
        joints, grips = self._make_joints()
        get_angle, set_velocity = lib.cpBodyGetAngle, lib.cpBodySetVelocity
        set_spin, space_step = lib.cpBodySetAngularVelocity, lib.cpSpaceStep
        cos, sin = math.cos, math.sin
        try:
            last = cfg.substeps - 1
            for i in range(cfg.substeps):
                if i == last:
                    self._without_position_correction(grips)
                for body, control, v, w in drives:
                    a = get_angle(body)
                    set_velocity(control, (v * cos(a), v * sin(a)))
                    set_spin(control, w)
                if i == 0:
                    space.step(dt)  # pymunk's bookkeeping of bodies added and shapes removed
                else:
                    space_step(raw_space, dt)
        finally:
            for joint in joints:
                lib.cpSpaceRemoveConstraint(raw_space, joint)
                lib.cpConstraintFree(joint)
        lib.cpSpaceSetCollisionBias(raw_space, self._collision_bias)
        self._floor_friction()
        self.step += 1
        for robot in self.robots:
            robot.trail.append(body_xy(robot.body))

    def _make_joints(self) -> tuple[list[Any], list[Any]]:
        """New drive (and grip) joints for this step, added in one fixed order.

        Joints remember the impulse of their last solve to warm-start the next; joints
        made afresh every control step mean none of that hidden state crosses a step
        boundary, so a snapshot taken between steps captures everything.
        """
        cfg = self.config
        raw_space = self.space._space
        joints: list[Any] = []
        grips: list[Any] = []
        for robot in self.robots:
            control, body = robot.control._body, robot.body._body
            pivot = lib.cpPivotJointNew2(control, body, (0.0, 0.0), (0.0, 0.0))
            lib.cpConstraintSetMaxBias(pivot, 0.0)
            lib.cpConstraintSetMaxForce(pivot, cfg.drive_force)
            gear = lib.cpGearJointNew(control, body, 0.0, 1.0)
            lib.cpConstraintSetMaxBias(gear, 0.0)
            lib.cpConstraintSetMaxForce(gear, cfg.drive_force * cfg.robot.radius)
            joints += [pivot, gear]
            if robot.held is not None and robot.grip_anchor is not None:
                grip = lib.cpPivotJointNew2(
                    body, robot.held.body._body, robot.grip_anchor, (0.0, 0.0)
                )
                lib.cpConstraintSetCollideBodies(grip, False)
                joints.append(grip)
                grips.append(grip)
        for joint in joints:
            lib.cpSpaceAddConstraint(raw_space, joint)
        return joints, grips

    def _without_position_correction(self, grips: Sequence[Any]) -> None:
        """Switch off overlap correction for the last sub-step of a control step.

        pymunk corrects overlaps with a hidden "bias" velocity that is carried into
        the next sub-step and that no API can read or write.  With correction off in
        the last sub-step, no body carries any across a control-step boundary, so a
        snapshot there is complete.  Overlaps are still corrected in the other
        sub-steps.
        """
        lib.cpSpaceSetCollisionBias(self.space._space, 1.0)
        for joint in grips:
            lib.cpConstraintSetMaxBias(joint, 0.0)

    def _floor_friction(self) -> None:
        """Slow sliding objects by the floor's friction over one control step."""
        dv = self.config.floor_deceleration * self.config.step_seconds
        for o in self.objects:
            if o.holder is not None:
                continue
            b = o.body._body
            vel = lib.cpBodyGetVelocity(b)
            vx, vy = float(vel.x), float(vel.y)
            speed = math.hypot(vx, vy)
            if speed > 0.0:
                k = max(0.0, speed - dv) / speed
                lib.cpBodySetVelocity(b, (vx * k, vy * k))
            w = lib.cpBodyGetAngularVelocity(b)
            if w != 0.0:
                lib.cpBodySetAngularVelocity(b, w * 0.5)

    # --- gripper ----------------------------------------------------------------------

    def in_reach(self, robot: PhysicalRobot) -> SimObject | None:
        """The free object in ``robot``'s gripper reach in front, nearest first, or ``None``."""
        spec = self.config.robot
        x, y = body_xy(robot.body)
        angle = body_angle(robot.body)
        hx, hy = math.cos(angle), math.sin(angle)
        best: tuple[float, SimObject] | None = None
        for o in self.objects:
            if o.holder is not None:
                continue
            ox, oy = body_xy(o.body)
            px, py = ox - x, oy - y
            ahead = px * hx + py * hy
            side = -px * hy + py * hx
            radius = o.radius
            gap = ahead - radius - spec.radius
            reachable = -radius <= gap <= spec.grip_reach
            if reachable and abs(side) <= spec.grip_half_width and (best is None or gap < best[0]):
                best = (gap, o)
        return best[1] if best else None

    def gripper(self, robot: PhysicalRobot, action: GripperAction) -> bool | None:
        """Act on the gripper: ``None`` when nothing was asked, else whether it worked."""
        if action == GripperAction.NONE:
            return None
        if action == GripperAction.GRIP:
            if robot.held is not None:
                return False
            target = self.in_reach(robot)
            if target is None:
                return False
            anchor = robot.body.world_to_local(target.body.position)
            self.attach(robot, target, (float(anchor.x), float(anchor.y)))
            return True
        if robot.held is None:
            return False
        self._detach(robot)
        return True

    def attach(self, robot: PhysicalRobot, obj: SimObject, anchor: tuple[float, float]) -> None:
        """``robot`` holds ``obj`` at ``anchor`` (mm, in the robot's frame)."""
        # The arm lifts the object: it leaves the floor (no floor friction), other
        # objects, other robots and the IR beams, but still meets walls.  The grip
        # joint itself is made with the drive joints each step.
        obj.shape.filter = _HELD_FILTER
        obj.holder = robot
        robot.held = obj
        robot.grip_anchor = anchor

    def _detach(self, robot: PhysicalRobot) -> None:
        obj = robot.held
        assert obj is not None
        obj.shape.filter = _OBJECT_FILTER
        obj.holder = None
        robot.held = None
        robot.grip_anchor = None

    # --- doors and parcels ----------------------------------------------------------------

    def set_door(self, room: str, open: bool) -> bool:
        """Open or close ``room``'s door; returns whether it changed (``KeyError``: no room)."""
        if room not in self.door_open:
            raise KeyError(room)
        if self.door_open[room] == open:
            return False
        self.door_open[room] = open
        self.door_shapes[room].filter = _OPEN_DOOR_FILTER if open else _WALL_FILTER
        return True

    def place_parcel(self, room: str, claim: str | None = None) -> str:
        """See :meth:`app.robot.office.RobotView.place_parcel`."""
        spots = [spot for spot in self.world.objects if spot.room == room]
        if not spots:
            raise ParcelError(f"room {room!r} has no object spot")
        spot = spots[0]
        free = [o for o in self.objects if o.holder is None]
        for obj in free:
            x, y = body_xy(obj.body)
            if math.hypot(x - spot.at[0], y - spot.at[1]) > PARCEL_SPOT_TOLERANCE:
                continue
            if claim is None or obj.claim in (None, claim):
                if claim is not None:
                    obj.claim = claim
                return obj.name
        # Another delivery's parcel lies at the spot: put this one down beside it.
        at = spot.at
        for dx, dy in _BESIDE_SPOT:
            cand = (spot.at[0] + dx * spot.radius, spot.at[1] + dy * spot.radius)
            if all(math.dist(cand, body_xy(o.body)) > o.radius + spot.radius + 2.0 for o in free):
                at = cand
                break
        name = f"parcel{self.next_parcel}"
        self.next_parcel += 1
        self.add_object(name, at, spot.radius).claim = claim
        return name

    def collect(self, object_id: str) -> None:
        """See :meth:`app.robot.sim.Simulator.collect`."""
        obj = self.object_named(object_id)
        if obj is None:
            raise ParcelError(f"no object {object_id!r} in the office")
        if obj.holder is not None:
            raise ParcelError(f"object {object_id!r} is in the robot's gripper")
        self.remove_object(obj)

    def robot_discs(self, robot: PhysicalRobot) -> FloatArray:
        """``(x, y, radius)`` rows of every other robot's body, in fleet order."""
        r = self.config.robot.radius
        rows = [(*body_xy(b.body), r) for b in self.robots if b is not robot]
        return np.asarray(rows, dtype=np.float64).reshape(-1, 3)
