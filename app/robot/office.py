"""One simulated office: its physics, its sensing and the robots in it, step by step.

An :class:`Office` joins :class:`~app.robot.physics.OfficePhysics` (the pymunk space,
doors, objects, bodies and grippers) and :class:`~app.robot.perception.OfficeSensing`
(rays, noise, camera, vision, room trackers) for N robots.  ``spawns`` lists each
robot's id, start pose and starting belief, in fleet order; that order is the order
of every per-robot operation in a tick (gripping first, then the common physics,
then sensing), so results are deterministic.  All robots advance together:
:meth:`Office.tick` takes one command per robot.  Snapshots are in
:mod:`app.robot.snapshot`.

Callers see an office through one robot's view: :class:`~app.robot.sim.Simulator`
(a one-robot office of its own) or :class:`~app.robot.fleet.FleetRobot` (one robot of
a shared office); both are :class:`~app.robot.body.RobotBody` s.
"""

from __future__ import annotations

from collections.abc import Sequence

from app.core.percept import MotorCommand, Percept
from app.robot.camera import Image
from app.robot.localisation import RoomTracker
from app.robot.perception import OfficeSensing, RobotSenses
from app.robot.physics import OfficePhysics, PhysicalRobot, body_xy
from app.robot.sensors import FloatArray
from app.robot.types import GroundTruth, ObjectTruth, Pose, SimConfig, StepResult
from app.robot.world import World

Spawn = tuple[str, Pose, str | None]
"""A robot to put in an office: its id, start pose and what it is told it believes."""


class Office:
    """The shared office: physics, sensing and N robots (see the module docstring)."""

    def __init__(self, world: World, seed: int, spawns: Sequence[Spawn], config: SimConfig) -> None:
        self.world = world
        self.seed = int(seed)
        self.config = config
        self.physics = OfficePhysics(world, [(rid, pose) for rid, pose, _ in spawns], config)
        self.sensing = OfficeSensing(world, config)
        self.sensing.refresh_doors(self.physics.door_open)
        self.senses = [
            RobotSenses(index, self.seed, world, config, belief)
            for index, (_, _, belief) in enumerate(spawns)
        ]
        # Everyone is in place before anyone looks: each first percept sees the others.
        for robot, senses in zip(self.physics.robots, self.senses, strict=True):
            senses.percept = self.sensing.sense(self.physics, robot, senses, MotorCommand.stop())

    @property
    def robots(self) -> list[PhysicalRobot]:
        """The robots' physical side, in fleet order."""
        return self.physics.robots

    @property
    def step(self) -> int:
        """Ticks run since the start (shared by every robot)."""
        return self.physics.step

    def percept(self, index: int) -> Percept:
        """Robot ``index``'s latest percept."""
        percept = self.senses[index].percept
        assert percept is not None  # set at construction
        return percept

    # --- the control cycle ----------------------------------------------------------

    def tick(self, commands: Sequence[MotorCommand]) -> list[StepResult]:
        """One control step for every robot: ``commands[i]`` is robot ``i``'s.

        Grippers act first (in robot order: of two robots reaching for one object the
        first gets it), then the shared physics runs once, then every robot senses.
        """
        physics = self.physics
        if len(commands) != len(physics.robots):
            raise ValueError(f"need {len(physics.robots)} commands, got {len(commands)}")
        grips = [
            physics.gripper(robot, cmd.gripper)
            for robot, cmd in zip(physics.robots, commands, strict=True)
        ]
        physics.advance(commands)
        results: list[StepResult] = []
        for robot, senses, command, grip in zip(
            physics.robots, self.senses, commands, grips, strict=True
        ):
            senses.percept = self.sensing.sense(physics, robot, senses, command)
            results.append(StepResult(physics.step, senses.percept, grip, robot.bumped))
        return results

    def advance(self, commands: Sequence[MotorCommand]) -> None:
        """Only the physics part of a step (wheels, sub-steps); sensors are not read."""
        self.physics.advance(commands)

    def read_ir(self, index: int) -> FloatArray:
        """Robot ``index``'s eight IR readings now (0..1023), noise from its own generator."""
        return self.sensing.read_ir(self.physics, self.physics.robots[index], self.senses[index])

    # --- doors, parcels and truth ---------------------------------------------------------

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door (takes effect from the next step)."""
        if self.physics.set_door(room, open):
            self.sensing.refresh_doors(self.physics.door_open)

    def ground_truth(self, index: int) -> GroundTruth:
        """The true state as seen for robot ``index`` (its pose and counters, the shared rest)."""
        robot = self.physics.robots[index]
        pose = robot.pose()
        world = self.world
        objects = []
        for o in self.physics.objects:
            x, y = body_xy(o.body)
            objects.append(ObjectTruth(o.name, x, y, world.region_at(x, y), o.holder is not None))
        return GroundTruth(
            step=self.physics.step,
            pose=pose,
            region=world.region_at(pose.x, pose.y),
            objects=tuple(objects),
            holding=robot.held.name if robot.held else None,
            doors=dict(self.physics.door_open),
            energy=robot.energy,
            collisions=robot.collisions,
            believed_room=self.senses[index].tracker.belief,
        )


class RobotView:
    """One robot's view of an office: its percept, truth and the office's shared state.

    The common part of :class:`~app.robot.sim.Simulator` and
    :class:`~app.robot.fleet.FleetRobot`; each adds how its robot steps (alone, or in
    its fleet's ticks) and how its office is saved.
    """

    _office: Office
    _index: int

    def _attach_view(self, office: Office, index: int) -> None:
        self._office = office
        self._index = index
        self.world = office.world
        self.seed = office.seed
        self.config = office.config

    @property
    def robot_id(self) -> str:
        """This robot's id in its office."""
        return self._office.physics.robots[self._index].id

    @property
    def tracker(self) -> RoomTracker:
        """The robot's room tracker (replaceable, e.g. to test another belief)."""
        return self._office.senses[self._index].tracker

    @tracker.setter
    def tracker(self, tracker: RoomTracker) -> None:
        self._office.senses[self._index].tracker = tracker

    @property
    def step_count(self) -> int:
        """Steps taken since the start of the run (the office's, shared by its robots)."""
        return self._office.step

    @property
    def trail(self) -> list[tuple[float, float]]:
        """Past robot positions (mm), oldest first, one per step."""
        return list(self._office.physics.robots[self._index].trail)

    def percept(self) -> Percept:
        """The latest percept (from the last step, or the start)."""
        return self._office.percept(self._index)

    def camera_image(self) -> Image:
        """A copy of the latest camera image (BGR, ``camera_model.height × width × 3``)."""
        return self._office.senses[self._index].image.copy()

    def door_open(self, room: str) -> bool:
        """Whether ``room``'s door is open now; ``KeyError`` for an unknown room."""
        return self._office.physics.door_open[room]

    def doors(self) -> dict[str, bool]:
        """Every room's door state, ``True`` = open."""
        return dict(self._office.physics.door_open)

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door (takes effect from the next step).

        A door closing on the robot pushes it out of the doorway, as physics would.
        """
        self._office.set_door(room, open)

    def place_parcel(self, room: str, claim: str | None = None) -> str:
        """A user puts a parcel at ``room``'s object spot (under its light); returns its id.

        When a free object already lies at the spot (within
        :data:`~app.robot.types.PARCEL_SPOT_TOLERANCE`), nothing is added and that
        object's id is returned, so calling this before every pick-up is safe.  With
        ``claim`` (a delivery's key) the parcel is that delivery's: an object at the spot
        claimed by another delivery is not reused, and the new parcel is put down beside
        it (several deliveries from one room, each with its own parcel).  New
        parcels are named ``parcel<n>`` with ``n`` counting on from the world file's
        objects.  Takes effect from the next step's sensing.  Raises
        :class:`~app.robot.types.ParcelError` for a room without an object spot.
        """
        return self._office.physics.place_parcel(room, claim)

    def held_object(self) -> str | None:
        """The id of the object in the gripper (ground truth), or ``None``."""
        held = self._office.physics.robots[self._index].held
        return None if held is None else held.name

    def object_ids(self) -> tuple[str, ...]:
        """The ids of every object in the office, in placement order."""
        return tuple(o.name for o in self._office.physics.objects)

    def collect(self, object_id: str) -> None:
        """The recipient takes object ``object_id`` away: it leaves the world.

        Raises :class:`~app.robot.types.ParcelError` when there is no such object or a
        robot holds it.
        """
        self._office.physics.collect(object_id)

    def pose(self) -> Pose:
        """The robot's true pose (ground truth); heading wrapped to [-π, π)."""
        return self._office.physics.robots[self._index].pose()

    def ground_truth(self) -> GroundTruth:
        """The true state for display and metrics."""
        return self._office.ground_truth(self._index)
