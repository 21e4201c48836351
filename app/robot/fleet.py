"""Several robots sharing one simulated office.

A :class:`Fleet` is one office (one pymunk space, its doors and objects) with N
robots, each with its own body, wheels, gripper, sensors, noise generator (seeded
per robot, see :func:`~app.robot.sim.robot_seed`), room tracker, energy and
collision counts.  The robots see each other with their IR and camera (a robot is
a mid-grey cylinder, never a door colour) and physics keeps them apart.

A fleet advances in **ticks**: one tick is one control step (64 ms) for every robot
at once; the physics runs once per tick with every robot's command.  Commands are
collected per tick and committed together:

* :meth:`Fleet.step` takes ``{robot_id: command}`` and runs one tick: the way for one
  loop that drives every robot (tests, experiments, :func:`~app.robot.driver.run_fleet`);
* :meth:`Fleet.submit` records one robot's command for the pending tick and
  :meth:`Fleet.commit` runs it; a robot without a command in a tick holds still
  (wheels stopped, gripper idle);
* :meth:`FleetRobot.step` submits and commits at once: one robot driven alone, the
  others still or with what they submitted;
* :meth:`FleetRobot.step_async` (the :class:`~app.robot.body.RobotBody` step) is a
  barrier for several asyncio loops in one process (one robot worker each): the tick
  runs when every *engaged* robot has submitted.  Every robot starts engaged (so the
  first tick waits for every loop); :meth:`FleetRobot.release` (parked, stopping)
  takes a robot out until its next ``step_async``, so a parked robot never holds the
  others up.  The commands of a
  tick depend only on the percepts, never on the order the loops happen to run in,
  so a fleet driven this way is deterministic too.

Nothing here blocks or reads a clock.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from app.core.percept import MotorCommand, Percept
from app.robot.doors import DoorReservations
from app.robot.office import Office, RobotView, Spawn
from app.robot.sim import resolve_start
from app.robot.snapshot import check_snapshot, load_office, robot_state, shared_state
from app.robot.types import GroundTruth, Pose, SimConfig, StepResult
from app.robot.world import World, WorldError, check_robot_positions

FLEET_SNAPSHOT_FORMAT = "fleet-1"
"""Version of the :meth:`Fleet.snapshot` dictionary layout."""


class Fleet:
    """N robots in one office.

    ``robots`` maps robot ids to starts (a start name or a :class:`Pose`), in fleet
    order; by default the world file's ``robots`` section (one robot ``r1`` at
    ``corridor`` when it has none).  Ids must be unique and the robots must not
    overlap (:class:`~app.robot.world.WorldError`).  ``tell_start`` is as for
    :class:`~app.robot.sim.Simulator`.  The same world, seed, robots, config and
    commands give bit-identical results; a one-robot fleet gives exactly what
    ``Simulator(world, seed, start)`` gives.

    With ``door_reservations`` (by default: when the fleet has several robots) the fleet
    keeps a :class:`~app.robot.doors.DoorReservations` for its robots: each tick it takes
    every command's ``door_request`` and answers in the robot's next percept
    (``door_granted`` True or False); without, every percept's ``door_granted`` is
    ``None`` (no reservations), as a solo robot's, so a one-robot fleet stays exactly a
    :class:`~app.robot.sim.Simulator`.
    """

    _reservations: DoorReservations | None = None

    def __init__(
        self,
        world: World,
        seed: int = 0,
        *,
        robots: Mapping[str, str | Pose] | None = None,
        config: SimConfig | None = None,
        tell_start: bool = True,
        door_reservations: bool | None = None,
    ) -> None:
        starts: Mapping[str, str | Pose] = (
            robots if robots is not None else {r.id: r.start for r in world.robots}
        )
        if not starts:
            raise ValueError("a fleet needs at least one robot")
        spawns: list[Spawn] = []
        for i, (robot_id, start) in enumerate(starts.items()):
            try:
                spawns.append((str(robot_id), *resolve_start(world, start, tell_start)))
            except KeyError:
                raise WorldError(
                    f"{world.name}: robots[{i}] {robot_id!r}: unknown start {start!r}"
                ) from None
        check_robot_positions(
            [(robot_id, pose.x, pose.y) for robot_id, pose, _ in spawns], world.name, "robots"
        )
        if door_reservations is None:
            door_reservations = len(spawns) > 1
        self._reservations = DoorReservations() if door_reservations else None
        self._build(Office(world, int(seed), spawns, config or SimConfig()))

    def _build(self, office: Office) -> None:
        self._office = office
        self.world = office.world
        self.seed = office.seed
        self.config = office.config
        self._robots = {
            robot.id: FleetRobot._view(self, office, robot.index) for robot in office.robots
        }
        self._pending: dict[str, MotorCommand] = {}
        # Every robot starts engaged, so the first tick waits for every loop; a loop that
        # parks or stops disengages its robot.
        self._engaged: set[str] = set(self._robots)
        self._waiters: dict[str, asyncio.Future[StepResult]] = {}
        self._light_doors()

    def _light_doors(self) -> None:
        """With reservations, every current percept gets its robot's answer."""
        reservations = self._reservations
        if reservations is not None:
            office = self._office
            for index, (robot_id, senses) in enumerate(
                zip(self._robots, office.senses, strict=True)
            ):
                granted = reservations.granted(robot_id)
                senses.percept = replace(office.percept(index), door_granted=granted)

    # --- robots -----------------------------------------------------------------------

    @property
    def robot_ids(self) -> tuple[str, ...]:
        """The robots' ids, in fleet order (the order of every per-robot operation)."""
        return tuple(self._robots)

    def robot(self, robot_id: str) -> FleetRobot:
        """The view of one robot (a :class:`~app.robot.body.RobotBody`)."""
        try:
            return self._robots[robot_id]
        except KeyError:
            raise KeyError(f"no robot {robot_id!r} in the fleet") from None

    def robots(self) -> tuple[FleetRobot, ...]:
        """Every robot's view, in fleet order."""
        return tuple(self._robots.values())

    def office_robots(self) -> tuple[FleetRobot, ...]:
        """Every robot of the office (the renderer's question), in fleet order."""
        return self.robots()

    def percept(self, robot_id: str) -> Percept:
        """``robot_id``'s latest percept (from the last tick, or the start)."""
        return self.robot(robot_id).percept()

    def pose(self, robot_id: str) -> Pose:
        """``robot_id``'s true pose (ground truth)."""
        return self.robot(robot_id).pose()

    def ground_truth(self) -> dict[str, GroundTruth]:
        """Every robot's ground truth, by id (objects and doors are the shared office's)."""
        return {robot_id: view.ground_truth() for robot_id, view in self._robots.items()}

    @property
    def step_count(self) -> int:
        """Ticks run since the start."""
        return self._office.step

    # --- ticks ------------------------------------------------------------------------

    def submit(self, robot_id: str, command: MotorCommand) -> None:
        """Record ``robot_id``'s command for the pending tick (replacing an earlier one)."""
        self.robot(robot_id)
        self._pending[robot_id] = command

    @property
    def pending(self) -> tuple[str, ...]:
        """The robots that have a command for the pending tick, in fleet order."""
        return tuple(r for r in self._robots if r in self._pending)

    def commit(self) -> dict[str, StepResult]:
        """Run the pending tick: every robot executes its submitted command, the others
        hold still.  Wakes every :meth:`FleetRobot.step_async` waiting for this tick."""
        commands = [self._pending.get(robot_id, MotorCommand.stop()) for robot_id in self._robots]
        self._pending = {}
        results = dict(zip(self._robots, self._office.tick(commands), strict=True))
        if self._reservations is not None:
            granted = self._reservations.update(
                {r: c.door_request for r, c in zip(self._robots, commands, strict=True)}
            )
            for index, robot_id in enumerate(self._robots):
                result = results[robot_id]
                percept = replace(result.percept, door_granted=granted[robot_id])
                self._office.senses[index].percept = percept
                results[robot_id] = replace(result, percept=percept)
        waiters, self._waiters = self._waiters, {}
        for robot_id, future in waiters.items():
            if not future.done():
                future.set_result(results[robot_id])
        return results

    def step(self, commands: Mapping[str, MotorCommand]) -> dict[str, StepResult]:
        """One tick with ``commands`` (robots not in it hold still); returns every result."""
        for robot_id, command in commands.items():
            self.submit(robot_id, command)
        return self.commit()

    def _commit_if_ready(self) -> None:
        if self._engaged and self._engaged.issubset(self._pending):
            self.commit()

    # --- the shared office ------------------------------------------------------------

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door for everyone (takes effect from the next tick)."""
        self._office.set_door(room, open)

    def door_open(self, room: str) -> bool:
        """Whether ``room``'s door is open now; ``KeyError`` for an unknown room."""
        return self._office.physics.door_open[room]

    def doors(self) -> dict[str, bool]:
        """Every room's door state, ``True`` = open."""
        return dict(self._office.physics.door_open)

    def place_parcel(self, room: str, claim: str | None = None) -> str:
        """A user puts a parcel in ``room`` (see :meth:`RobotView.place_parcel`)."""
        return self._office.physics.place_parcel(room, claim)

    def collect(self, object_id: str) -> None:
        """The recipient takes an object away (see :meth:`RobotView.collect`)."""
        self._office.physics.collect(object_id)

    def object_ids(self) -> tuple[str, ...]:
        """The ids of every object in the office, in placement order."""
        return tuple(o.name for o in self._office.physics.objects)

    # --- snapshot / restore -----------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The whole office and every robot as a JSON-serialisable dict.

        Taken between ticks (commands submitted but not committed are not saved).
        """
        office = self._office
        return {
            "format": FLEET_SNAPSHOT_FORMAT,
            "world": self.world.name,
            "seed": self.seed,
            **shared_state(office),
            "robots": [
                {"id": robot.id, **robot_state(office, robot.index)} for robot in office.robots
            ],
            **(
                {}
                if self._reservations is None
                else {"door_reservations": self._reservations.state()}
            ),
        }

    @classmethod
    def restore(
        cls,
        world: World,
        snap: Mapping[str, Any],
        *,
        config: SimConfig | None = None,
        door_reservations: bool | None = None,
    ) -> Fleet:
        """A fleet in the state ``snap`` was taken in (same world and config).

        Ticking the restored fleet gives exactly what ticking the original would have,
        door reservations included (``door_reservations`` as for the constructor; a
        snapshot without them starts with no doorway held).  Raises ``ValueError`` for a
        snapshot of another format or world.
        """
        check_snapshot(world, snap, FLEET_SNAPSHOT_FORMAT)
        spawns = [
            (
                str(r["id"]),
                Pose(float(r["robot"]["x"]), float(r["robot"]["y"]), float(r["robot"]["angle"])),
                None,
            )
            for r in snap["robots"]
        ]
        fleet = cls.__new__(cls)
        # Built directly: robots in contact may be closer than a fresh start allows.
        if door_reservations is None:
            door_reservations = len(spawns) > 1
        fleet._reservations = DoorReservations() if door_reservations else None
        fleet._build(Office(world, int(snap["seed"]), spawns, config or SimConfig()))
        load_office(fleet._office, snap, snap["robots"])
        saved = snap.get("door_reservations")
        if fleet._reservations is not None and saved is not None:
            fleet._reservations.load(saved)
        fleet._light_doors()
        return fleet


class FleetRobot(RobotView):
    """One robot of a :class:`Fleet` (a :class:`~app.robot.body.RobotBody`).

    ``percept``, ``pose``, ``ground_truth``, ``trail``, ``held_object``,
    ``camera_image`` and ``tracker`` are this robot's; ``step_count``, doors and
    parcels are the shared office's.  :meth:`step` submits this robot's command and
    runs the tick at once; :meth:`step_async` waits for the other engaged robots.
    ``snapshot`` saves the whole fleet (restore it with :meth:`Fleet.restore`).
    Made by the fleet, not directly.
    """

    fleet: Fleet

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a FleetRobot is made by its Fleet (Fleet.robot(robot_id))")

    @classmethod
    def _view(cls, fleet: Fleet, office: Office, index: int) -> FleetRobot:
        view = cls.__new__(cls)
        view.fleet = fleet
        view._attach_view(office, index)
        return view

    def step(self, command: MotorCommand) -> StepResult:
        """Submit ``command`` and run the tick now (robots without a command hold still).

        Never blocks.  Any :meth:`step_async` waiting for this tick is woken.
        """
        self.fleet.submit(self.robot_id, command)
        return self.fleet.commit()[self.robot_id]

    def advance(self, command: MotorCommand) -> None:
        """Only the physics of a tick in which this robot drives and the others hold still."""
        self.fleet._pending.clear()
        commands = [MotorCommand.stop()] * len(self._office.robots)
        commands[self._index] = command
        self._office.advance(commands)

    async def step_async(self, command: MotorCommand) -> StepResult:
        """Engage this robot, submit ``command`` and wait until the tick has run.

        The tick runs when every engaged robot has submitted (the last one to submit
        runs it, without waiting).  Call from the event loop's thread only.
        """
        fleet = self.fleet
        fleet._engaged.add(self.robot_id)
        fleet.submit(self.robot_id, command)
        future: asyncio.Future[StepResult] = asyncio.get_running_loop().create_future()
        fleet._waiters[self.robot_id] = future
        fleet._commit_if_ready()
        try:
            return await future
        except asyncio.CancelledError:
            # A cancelled loop takes its command back and stops holding the others up.
            fleet._waiters.pop(self.robot_id, None)
            fleet._pending.pop(self.robot_id, None)
            self.release()
            raise

    def release(self) -> None:
        """Stop waiting for this robot (it parks: it holds still in the ticks that follow).

        If every other engaged robot has already submitted, the tick runs now.  The next
        :meth:`step_async` engages the robot again.
        """
        fleet = self.fleet
        fleet._engaged.discard(self.robot_id)
        fleet._commit_if_ready()

    disengage = release
    """The fleet's own word for :meth:`release`."""

    def office_robots(self) -> tuple[FleetRobot, ...]:
        """Every robot of the shared office, in fleet order."""
        return self.fleet.robots()

    def snapshot(self) -> dict[str, Any]:
        """The whole fleet's snapshot (:meth:`Fleet.snapshot`): the office is shared."""
        return self.fleet.snapshot()
