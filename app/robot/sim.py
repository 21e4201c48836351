"""The solo robot: one Khepera II-like robot in an office of its own.

One :meth:`Simulator.step` is one control cycle of ``SimConfig.step_seconds`` (64 ms):
the command's wheel speeds drive the robot through ``substeps`` fixed physics
sub-steps, then every sensor is read and the room tracker updated.  The simulator is
synchronous and reads no clock; pacing belongs to its caller.

The office behind it is :class:`~app.robot.office.Office` (physics in
:mod:`app.robot.physics`, sensing in :mod:`app.robot.perception`, snapshots in
:mod:`app.robot.snapshot`); a :class:`Simulator` is one
:class:`~app.robot.body.RobotBody`, as is a robot of a shared
:class:`~app.robot.fleet.Fleet`.

Units: mm, mm/s, radians, grams; time in seconds for physics, steps for everything
the robot's software sees.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from app.core.percept import MotorCommand
from app.robot.office import Office, RobotView
from app.robot.sensors import FloatArray
from app.robot.snapshot import (
    SNAPSHOT_FORMAT,
    check_snapshot,
    load_office,
    robot_state,
    shared_state,
)
from app.robot.types import (
    PARCEL_SPOT_TOLERANCE,
    GroundTruth,
    ObjectTruth,
    ParcelError,
    Pose,
    SimConfig,
    StepResult,
    robot_seed,
)
from app.robot.world import StartPose, World

__all__ = [
    "PARCEL_SPOT_TOLERANCE",
    "SNAPSHOT_FORMAT",
    "GroundTruth",
    "ObjectTruth",
    "ParcelError",
    "Pose",
    "SimConfig",
    "Simulator",
    "StepResult",
    "check_snapshot",
    "resolve_start",
    "robot_seed",
]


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


class Simulator(RobotView):
    """A solo robot in an office of its own: physics, sensors, vision and room tracker.

    ``start`` names one of the world's start poses or is a :class:`Pose`.  With
    ``tell_start`` the robot is told where it was put (the tracker starts believing
    the named start's region, as an operator placing the robot would tell it);
    otherwise, and always for a bare :class:`Pose`, it starts not knowing.  The same
    world, seed, config and commands give bit-identical results.  The world file's
    ``robots`` section is not used: the one robot ``r1`` is put at ``start``.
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
        self._attach_view(
            Office(world, int(seed), [("r1", pose, belief)], config or SimConfig()), 0
        )

    # --- the control cycle ----------------------------------------------------------

    def step(self, command: MotorCommand) -> StepResult:
        """Run one control step: act on ``command`` (wheel fractions clipped to [-1, 1],
        then the gripper), advance the physics, read every sensor, update the tracker."""
        return self._office.tick((command,))[0]

    async def step_async(self, command: MotorCommand) -> StepResult:
        """:meth:`step` (a solo robot never waits for anyone)."""
        return self.step(command)

    def release(self) -> None:
        """Nothing to do: no other robot waits for a solo robot."""

    def advance(self, command: MotorCommand) -> None:
        """Only the physics part of a step (wheels, sub-steps); sensors are not read.

        :meth:`step` does this and more; benchmarks call it directly to time physics alone.
        """
        self._office.advance((command,))

    def read_ir(self) -> FloatArray:
        """The eight IR readings now (0..1023), drawing their noise from the run's RNG."""
        return self._office.read_ir(0)

    def office_robots(self) -> tuple[Simulator, ...]:
        """Every robot of this office: this one."""
        return (self,)

    # --- snapshot / restore ---------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """The complete state as a JSON-serialisable dict (see :meth:`restore`)."""
        return {
            "format": SNAPSHOT_FORMAT,
            "world": self.world.name,
            "seed": self.seed,
            **shared_state(self._office),
            **robot_state(self._office, 0),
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
        load_office(sim._office, snap, [snap])
        return sim
