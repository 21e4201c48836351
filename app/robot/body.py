"""The one robot interface: what a controller (the robot worker) may do with its robot.

A :class:`RobotBody` is one robot in a running office, whatever runs the office:

* :class:`~app.robot.sim.Simulator` — a solo robot with a one-robot office of its own;
* :class:`~app.robot.fleet.FleetRobot` — one robot of an in-process
  :class:`~app.robot.fleet.Fleet`, whose ticks wait for every engaged robot;
* :class:`~app.world.remote.RemoteBody` — a robot of a world in another process
  (``errand world``): every call that may have to wait for the world is ``async``
  (:meth:`RobotBody.step_async`), the others answer from what the last tick reported.

Contract:

* :meth:`~RobotBody.percept` is the percept of the last tick (or the start); the
  robot's software decides on it and only on it;
* ``await step_async(command)`` executes ``command`` in the next tick and returns
  that tick's :class:`~app.robot.types.StepResult`; it *engages* the robot (the
  office waits for it) until :meth:`~RobotBody.release`, after which the office's
  ticks go on without it and the robot holds still;
* :meth:`~RobotBody.ground_truth` and :meth:`~RobotBody.pose` are for display,
  metrics and judging only, never for the robot's software;
* doors and parcels are the office's, shared by every robot in it (an operator's and
  the office users' actions, not the robot's);
* :meth:`~RobotBody.snapshot` returns what the controller should store to resume the
  office after a crash: a JSON-serialisable dict, or ``None`` when the office keeps
  its own checkpoints (a world process).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from app.core.percept import MotorCommand, Percept
from app.robot.types import GroundTruth, Pose, StepResult
from app.robot.world import World


@runtime_checkable
class RobotBody(Protocol):
    """One robot in a running office (see the module docstring for the contract)."""

    @property
    def robot_id(self) -> str:
        """The robot's id in its office."""
        ...

    @property
    def world(self) -> World:
        """The world file the office was built from."""
        ...

    @property
    def step_count(self) -> int:
        """Ticks the office has run since its start."""
        ...

    def percept(self) -> Percept:
        """The latest percept (from the last tick, or the start)."""
        ...

    async def step_async(self, command: MotorCommand) -> StepResult:
        """Execute ``command`` in the next tick and return its result (engages the robot)."""
        ...

    def release(self) -> None:
        """Stop being waited for: the office ticks on without this robot, which holds still."""
        ...

    def pose(self) -> Pose:
        """The robot's true pose (ground truth: display and metrics only)."""
        ...

    def ground_truth(self) -> GroundTruth:
        """The true state for display and metrics (this robot's, and the shared office)."""
        ...

    def doors(self) -> dict[str, bool]:
        """Every room's door state, ``True`` = open."""
        ...

    def door_open(self, room: str) -> bool:
        """Whether ``room``'s door is open now; ``KeyError`` for an unknown room."""
        ...

    def set_door(self, room: str, open: bool) -> None:
        """Open or close ``room``'s door for every robot (from the next tick on)."""
        ...

    def place_parcel(self, room: str, claim: str | None = None) -> str:
        """A user puts a parcel at ``room``'s object spot for delivery ``claim``; its id."""
        ...

    def collect(self, object_id: str) -> None:
        """The recipient takes ``object_id`` away (``ParcelError`` if unknown or held)."""
        ...

    def snapshot(self) -> dict[str, Any] | None:
        """The office's state to store for a restart, or ``None`` when the office keeps it."""
        ...


@runtime_checkable
class LocalBody(RobotBody, Protocol):
    """A robot whose office runs in this process and can step it at once, synchronously
    (a solo :class:`~app.robot.sim.Simulator`, or one robot of a
    :class:`~app.robot.fleet.Fleet`, stepped while the others hold still): what the
    experiments' drivers and the tests use."""

    @property
    def trail(self) -> list[tuple[float, float]]:
        """Past positions (mm), oldest first, one per step (ground truth)."""
        ...

    def step(self, command: MotorCommand) -> StepResult:
        """Run one tick with ``command`` now and return its result; never blocks."""
        ...

    def held_object(self) -> str | None:
        """The id of the object in the gripper (ground truth), or ``None``."""
        ...
