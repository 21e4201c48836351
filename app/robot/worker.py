"""The robot worker: planner, behaviour modules and simulator joined in one asyncio loop.

Each step the worker runs the active module's controller on the simulated robot's
percept (:class:`~app.robot.driver.ModuleSession`), applies the motor command, and
steps the simulator.  It talks to the planner only at *check events*:

* the module reached its goal → ``ModuleSucceeded`` (the planner advances, records a
  checkpoint after a subtask, completes the task after its last module, and may switch
  tasks by Eq 5);
* the robot recognised the room it is in (its believed room changed) → ``RoomRecognised``;
* the module is stuck (no progress, or no goal within the module budget) → ``ModuleStuck``
  (the planner retries — a fresh module, with the parcel put down again for a pick-up —
  and fails the task with a reason after bounded tries);
* an operator's door change reached the world → ``DoorChanged``.

Crash safety: every report writes the simulator snapshot to the robot's row in the
report's own transaction, so after a crash (even ``kill -9``) the worker restores the
world as it was at the last report or periodic save and the planner gives the robot
its own task back.  Goals
are states (in the room, holding the object, …), so a module that is re-run after a
restore succeeds at once if it had already succeeded: nothing is done twice, and the
planner's fencing tokens refuse any report from an older process of the same robot.

Pacing: ``speed`` 1 runs one 64 ms step per 64 ms of wall time, 0 as fast as possible
(yielding to the event loop every ``yield_every`` steps, so the API never starves).  The
speed is read again whenever it may have changed.

Off the per-step path: the lease is renewed when a third of it has passed on the
planner's clock (and at least every ``heartbeat_s`` of wall time, which is how a Wait
from another process reaches a working robot); the robot's row is written once a wall
second; telemetry is built at most ``telemetry_hz`` times a wall second, and only when
someone listens (a ``publish`` callback).  Only check events talk to the planner.

A database error the loop cannot tell from an outage is a bug: only connection, lock
and timeout errors (:func:`app.db.outage.is_outage`, handed in by the bootstrap) are
waited out and retried.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any, Protocol

from app.behaviour import ModuleStatus
from app.core.clock import Clock
from app.core.modules import ModuleName
from app.core.percept import GripperAction, MotorCommand
from app.core.robot_state import RobotState, RobotStatus
from app.core.telemetry import ObjectMark, RobotTelemetry, TelemetryPose
from app.robot.body import RobotBody
from app.robot.driver import DriveStep, ModuleSession
from app.robot.sim import ParcelError, Pose, Simulator, StepResult
from app.robot.world import World
from app.scheduler.errors import BrokenInvariant, DomainError, LeaseLost, ReportMismatch
from app.scheduler.service import QueueService
from app.scheduler.views import (
    Assignment,
    CheckEvent,
    Directive,
    DoorBlocked,
    DoorChanged,
    ModuleStuck,
    ModuleSucceeded,
    RoomRecognised,
)

log = logging.getLogger("errand.worker")


class RobotStatePort(Protocol):
    """Where the worker keeps its robot's last state and simulator snapshot."""

    async def save(
        self, state: RobotState, now: datetime, snapshot: dict[str, Any] | None = None
    ) -> None: ...

    async def snapshot(self, robot_id: str) -> dict[str, Any] | None: ...


StallReporter = Callable[[str, int, str | None, datetime, datetime], Awaitable[object]]
"""``(robot_id, delivery_id, room, since, now)``: the robot has waited at a closed door
since ``since`` (called once per wait, past ``WorkerConfig.stall_notice_s``)."""


@dataclass
class WorkerConfig:
    """Tunables of the loop (all have sensible defaults)."""

    robot_id: str = "r1"
    step_s: float = 0.064
    """Simulated seconds per control step."""
    save_every: int = 250
    """Steps between periodic snapshot saves (a crash loses at most this much motion)."""
    heartbeat_s: float = 2.0
    """Wall seconds between lease renewals while working (each also tells whether Wait
    holds the task); the lease is renewed sooner when a third of it has passed on the
    planner's clock (simulated time runs faster than the wall's)."""
    telemetry_hz: float = 10.0
    """Most telemetry events per wall second."""
    module_budget: int = 3000
    """Steps a module may run (not counting waiting at a closed door) before it is stuck."""
    idle_poll_s: float = 0.5
    """How often a parked robot looks at the queue when nothing wakes it."""
    park: bool = False
    """With no work, first drive to a parking place (the *park* module: out of the lamp's
    light and the doorways, by a wall), so idle robots stand out of the others' way."""
    park_budget: int = 400
    """Steps the park module may take before the robot stops where it is."""
    doors_poll_s: float | None = 0.25
    """Seconds (planner's clock) between reads of the door wishes; None: every step."""
    retry_s: float = 1.0
    """Back-off after a database error."""
    state_every_s: float = 1.0
    """Wall seconds between writes of the robot's row (pose, module) for other processes."""
    yield_every: int = 8
    """At speed 0, steps between yields to the event loop (the API's requests run then)."""
    stall_notice_s: float = 30.0
    """Seconds (planner's clock) at a closed door before ``on_stall`` is called, once."""
    door_wait_s: float | None = 120.0
    """Seconds (planner's clock) at a closed door before a robot that carries nothing
    sets the delivery aside (``DoorBlocked``) and works on something else; None: never
    (carrying, it always waits)."""


@dataclass
class TaskStats:
    """Per-delivery step accounting, for ``errand simulate`` and the experiments."""

    steps: int = 0
    first_step: int | None = None
    done_step: int | None = None
    object_name: str | None = None
    delivered_region: str | None = None


@dataclass
class WorkerStats:
    """What the worker has done since it started."""

    steps: int = 0
    reports: int = 0
    switches: int = 0
    stuck_reports: int = 0
    """Modules reported stuck (no progress, or over the module budget) to the planner."""
    tasks: dict[int, TaskStats] = field(default_factory=dict)
    finished: list[int] = field(default_factory=list)
    modules: list[tuple[int, str, str | None]] = field(default_factory=list)
    """(step, module, behaviour) whenever the pair changes: Fig. 10's sequences."""
    locations: list[tuple[int, str | None]] = field(default_factory=list)
    """(step, believed room) whenever it changes: Fig. 11b."""


class Pacer:
    """Keeps the loop at ``speed`` × real time (0: as fast as possible).

    At speed 0 it yields to the event loop every ``yield_every`` steps: a yield costs
    an event-loop turn, far more than a step's bookkeeping, and every few steps is
    often enough for the other tasks (the API) to run between them.
    """

    def __init__(self, step_s: float, speed: float, *, yield_every: int = 1) -> None:
        if yield_every < 1:
            raise ValueError(f"yield_every must be >= 1, got {yield_every}")
        self.step_s = step_s
        self.speed = speed
        self.yield_every = yield_every
        self._origin = time.monotonic()
        self._steps = 0

    def set_speed(self, speed: float) -> None:
        if speed != self.speed:
            self.speed = speed
            self._origin = time.monotonic()
            self._steps = 0

    async def tick(self, wake: asyncio.Event | None = None) -> None:
        """Wait until the next step is due (or just yield at speed 0).

        A set ``wake`` ends the wait early: a speed change or a Wait must not sit behind
        a long pause between two slow steps.
        """
        self._steps += 1
        if self.speed <= 0:
            if self._steps % self.yield_every == 0:
                await asyncio.sleep(0)
            return
        due = self._origin + self._steps * self.step_s / self.speed
        delay = due - time.monotonic()
        if delay < -1.0:  # fell far behind (e.g. a slow database): do not sprint to catch up
            self._origin, self._steps = time.monotonic(), 0
            delay = 0.0
        if wake is None:
            await asyncio.sleep(max(0.0, delay))
            return
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(wake.wait(), timeout=max(0.0, delay))


class RobotWorker:
    """One robot: claims modules from the planner and runs them on its robot.

    The robot is a :class:`~app.robot.body.RobotBody`: by default a solo
    :class:`~app.robot.sim.Simulator` the worker restores from its last snapshot (or
    starts at ``start``); ``sim=`` hands it another, e.g. one robot of a shared office
    (``sim=fleet.robot(id)``, one worker per robot; their ticks meet in ``step_async``).
    Give ``advance_time`` (simulated time) to one of them only: a tick is one step for
    all.  ``publish`` receives :class:`~app.core.telemetry.RobotTelemetry` records;
    ``outage`` says which exceptions are a database outage to wait out (anything else
    propagates out of :meth:`run`); the bootstrap passes the storage adapter's own
    (:func:`app.db.outage.is_outage`), the default knows only lost connections and
    timeouts.

    Lifecycle: construct, then ``await run(stop)``; it returns when ``stop`` is set
    (or, with ``until_idle``, when the robot parks with nothing to do).  ``wake`` is
    set by whoever changes the queue, the doors or the speed in this process, so the
    worker reacts at once instead of at its next poll.
    """

    def __init__(
        self,
        world: World,
        queue: QueueService,
        robots: RobotStatePort,
        clock: Clock,
        *,
        config: WorkerConfig | None = None,
        seed: int = 1,
        start: str | Pose = "corridor",
        speed: float | Callable[[], Awaitable[float]] = 1.0,
        door_wishes: Callable[[], Awaitable[Mapping[str, bool]]] | None = None,
        publish: Callable[[RobotTelemetry], None] | None = None,
        advance_time: Callable[[float], object] | None = None,
        on_step: Callable[[RobotBody, int], None] | None = None,
        wake: asyncio.Event | None = None,
        sim: RobotBody | None = None,
        outage: Callable[[BaseException], bool] | None = None,
        on_stall: StallReporter | None = None,
    ) -> None:
        self.world = world
        self.queue = queue
        self.robots = robots
        self.clock = clock
        self.config = config or WorkerConfig()
        self.robot_id = self.config.robot_id
        self.seed = seed
        self.start = start
        self._speed = speed
        self._door_wishes = door_wishes
        self._publish = publish
        self._advance_time = advance_time
        self._on_step = on_step
        self._outage = outage or _connection_lost
        self._on_stall = on_stall
        self._door_wait_since: datetime | None = None
        self._door_wait_told = False
        self.wake = wake or asyncio.Event()
        self.sim: RobotBody | None = sim
        self._given_sim = sim is not None
        self._loaded = False
        self._doors: dict[str, bool] = {}
        self.assignment: Assignment | None = None
        self.session: ModuleSession | None = None
        self.stats = WorkerStats()
        self.status: RobotStatus = RobotStatus.STARTING
        self._module_steps = 0
        self._module_started_in: str | None = None
        self._needs_parking = False
        self._parking: ModuleSession | None = None
        self._believed: str | None = None
        self._last_pair: tuple[str, str | None] | None = None
        self._last_telemetry = 0.0
        self._last_heartbeat_wall = 0.0
        self._renew_by = 0.0
        self._last_doors = 0.0
        self._last_state = 0.0
        self._pacer = Pacer(self.config.step_s, 1.0, yield_every=self.config.yield_every)

    # ----------------------------------------------------------------------------------
    # set-up

    async def load(self) -> RobotBody:
        """Restore the robot's world from its last snapshot, or start a fresh solo one.

        A body given at construction (one robot of a shared office, which its owner
        restores as a whole, or a simulator its owner built) is used as it is.
        """
        snapshot = None if self._given_sim else await self.robots.snapshot(self.robot_id)
        sim: RobotBody
        if self._given_sim:
            if self.sim is None:
                raise BrokenInvariant(f"robot {self.robot_id}: its given body is gone")
            sim = self.sim
        elif snapshot is not None:
            sim = Simulator.restore(self.world, snapshot)
            log.info("robot %s restored at step %d", self.robot_id, sim.step_count)
        else:
            sim = Simulator(self.world, seed=self.seed, start=self.start)
        self.sim = sim
        self._loaded = True
        self._doors = dict(sim.doors())
        self._believed = sim.percept().believed_room
        self.stats.locations.append((sim.step_count, self._believed))
        return sim

    # ----------------------------------------------------------------------------------
    # the loop

    async def run(self, stop: asyncio.Event, *, until_idle: bool = False) -> WorkerStats:
        """Work until ``stop`` is set (or until idle); returns what was done."""
        sim = self.sim if self._loaded and self.sim is not None else await self.load()
        try:
            return await self._loop(sim, stop, until_idle)
        finally:
            sim.release()  # the other robots of the office go on without this one

    async def _loop(self, sim: RobotBody, stop: asyncio.Event, until_idle: bool) -> WorkerStats:
        await self._refresh_speed()
        await self._apply_doors(force=True)
        while not stop.is_set():
            try:
                if self.wake.is_set():
                    self.wake.clear()
                    await self._refresh_speed()
                    await self._apply_doors(force=True)
                    await self._heartbeat(force=True)
                if self.assignment is None:
                    await self._take(await self.queue.claim(self.robot_id, self._believed))
                    if self.assignment is None:
                        if await self._drive_to_parking(sim):
                            continue
                        await self._park(sim)
                        if until_idle:
                            break
                        await self._idle(stop)
                        continue
                await self._step(sim)
                await self._pacer.tick(self.wake)
            except LeaseLost as exc:
                log.info("robot %s lost its lease (%s); claiming again", self.robot_id, exc.reason)
                self._drop()
            except ReportMismatch as exc:
                log.info("robot %s: stale report ignored (%s)", self.robot_id, exc)
                self._drop()
            except DomainError:
                raise
            except Exception as exc:  # the database may be away for a moment: wait, retry
                if not self._outage(exc):
                    raise  # a bug, not an outage: surface it
                log.warning(
                    "robot %s: %s; retrying in %.1fs", self.robot_id, exc, self.config.retry_s
                )
                await _sleep_or_stop(stop, self.config.retry_s)
        await self._save(sim, with_snapshot=True)
        return self.stats

    async def _step(self, sim: RobotBody) -> None:
        if self.assignment is None or self.session is None:
            raise BrokenInvariant(f"robot {self.robot_id}: a step without a module to run")
        if self.assignment.paused:
            await self._sim_step(sim, MotorCommand.stop())
            self._after_step(sim, None)
            self.status = RobotStatus.PAUSED
            await self._heartbeat()
            self._telemetry(sim, None)
            return
        # Refused a doorway another robot holds (door reservations): a wait of its own.
        refused = sim.percept().door_granted is False
        control = self.session.decide()
        drive = self.session.apply(control, await self._sim_step(sim, control.command))
        blocked = drive.status is ModuleStatus.BLOCKED
        self._module_steps += 0 if blocked else 1
        self._after_step(sim, drive)
        self.status = _step_status(blocked, for_doorway=refused)
        blocked_since = await self._watch_door_wait(blocked and not refused)
        self._telemetry(sim, drive)
        if blocked_since is not None:
            room = str(self.assignment.params.get("room") or self.assignment.to_room)
            self._door_wait_since, self._door_wait_told = None, False
            await self._report(sim, DoorBlocked(room, blocked_since, self._believed))
            return
        believed = drive.result.percept.believed_room
        if drive.result.grip and self.assignment is not None:
            held = sim.ground_truth().holding
            if held is not None:  # a successful grip (a release also reports True)
                self._task(self.assignment.delivery_id).object_name = held
        if drive.status is ModuleStatus.SUCCEEDED:
            await self._report_success(sim, believed)
        elif drive.status is ModuleStatus.STUCK or self._module_steps > self.config.module_budget:
            reason = (
                "no progress for the module's stuck limit"
                if drive.status is ModuleStatus.STUCK
                else f"goal not reached within {self.config.module_budget} steps"
            )
            self.stats.stuck_reports += 1
            await self._report(
                sim,
                ModuleStuck(
                    self.assignment.subtask_index,
                    self.assignment.module_index,
                    f"{self.assignment.module}: {reason}",
                    believed,
                    self._module_steps,
                ),
            )
        elif believed != self._believed and believed is not None:
            self._believed = believed
            self.stats.locations.append((sim.step_count, believed))
            await self._report(sim, RoomRecognised(believed))
        else:
            await self._apply_doors()
            await self._heartbeat()
        if sim.step_count % self.config.save_every == 0:
            await self._save(sim, with_snapshot=True)
        elif time.monotonic() - self._last_state > self.config.state_every_s:
            await self._save(sim, with_snapshot=False)

    def _after_step(self, sim: RobotBody, drive: DriveStep | None) -> None:
        self.stats.steps += 1
        if self._advance_time is not None:
            self._advance_time(self.config.step_s)
        if self.assignment is not None:
            stats = self._task(self.assignment.delivery_id)
            stats.steps += 1
            if stats.first_step is None:
                stats.first_step = sim.step_count
        if drive is not None:
            pair = (drive.control.module, drive.control.behaviour)
            if pair != self._last_pair:
                self._last_pair = pair
                self.stats.modules.append((sim.step_count, *pair))
        if self._on_step is not None:
            self._on_step(sim, sim.step_count)

    async def _watch_door_wait(self, waiting: bool) -> datetime | None:
        """Time a wait at a closed door; past ``stall_notice_s``, tell ``on_stall`` once.

        Past ``door_wait_s`` without a parcel aboard: since when it waited (the caller
        sets the delivery aside); else None.
        """
        if not waiting:
            self._door_wait_since, self._door_wait_told = None, False
            return None
        now = self.clock.now()
        if self._door_wait_since is None:
            self._door_wait_since = now
            return None
        waited = (now - self._door_wait_since).total_seconds()
        limit = self.config.door_wait_s
        a = self.assignment
        if limit is not None and a is not None and not a.carrying and waited >= limit:
            return self._door_wait_since
        if self._door_wait_told or self._on_stall is None or self.assignment is None:
            return None
        if waited >= self.config.stall_notice_s:
            self._door_wait_told = True
            a = self.assignment
            await self._on_stall(
                self.robot_id, a.delivery_id, a.params.get("room"), self._door_wait_since, now
            )
        return None

    # ----------------------------------------------------------------------------------
    # check events

    async def _report_success(self, sim: RobotBody, believed: str | None) -> None:
        if self.assignment is None:
            raise BrokenInvariant(f"robot {self.robot_id}: a success without an assignment")
        if believed != self._believed and believed is not None:
            self._believed = believed
            self.stats.locations.append((sim.step_count, believed))
        event = ModuleSucceeded(
            self.assignment.subtask_index,
            self.assignment.module_index,
            self._module_steps,
            self._module_started_in,
            believed,
        )
        if self.assignment.module == ModuleName.RELEASE_OBJECT:
            stats = self._task(self.assignment.delivery_id)
            truth = sim.ground_truth()
            obj = next((o for o in truth.objects if o.name == stats.object_name), None)
            stats.delivered_region = obj.region if obj else None
        await self._report(sim, event)

    async def _report(self, sim: RobotBody, event: CheckEvent) -> None:
        if self.assignment is None:
            raise BrokenInvariant(f"robot {self.robot_id}: a report without an assignment")
        # The robot's row and snapshot are written in the report's own transaction: a
        # crash leaves the world and the planner's belief both before or both after it.
        state, snapshot = self._state(sim), sim.snapshot()
        self._last_state = time.monotonic()
        try:
            directive = await self.queue.report(
                self.robot_id,
                self.assignment.delivery_id,
                self.assignment.lease_token,
                event,
                robot=state,
                snapshot=snapshot,
            )
        except DomainError:
            # Refused (fenced, a duplicate): nothing was written; the world still is.
            await self.robots.save(state, self.clock.now(), snapshot)
            raise
        self.stats.reports += 1
        self._finish(sim, directive)
        await self._take(directive.assignment, previous=self.assignment)
        self._leased()  # a report renews the lease too
        await self._drop_orphan_object(sim)

    def _finish(self, sim: RobotBody, directive: Directive) -> None:
        if directive.decision is not None and directive.decision.switch:
            self.stats.switches += 1
        for delivery_id in directive.finished:
            stats = self._task(delivery_id)
            stats.done_step = sim.step_count
            self.stats.finished.append(delivery_id)
            if stats.object_name is not None:
                with contextlib.suppress(ParcelError):
                    sim.collect(stats.object_name)  # the recipient takes the parcel

    @staticmethod
    async def _sim_step(sim: RobotBody, command: MotorCommand) -> StepResult:
        """One step: alone, at once; in a shared office, when every robot has moved."""
        return await sim.step_async(command)

    async def _drop_orphan_object(self, sim: RobotBody) -> None:
        """Holding an object no task of ours carries (its task failed or was cancelled)?

        Put it down where the robot stands, so the next pick-up is not fooled by a full
        gripper; the parcel stays there for a person to collect.
        """
        if sim.ground_truth().holding is None:
            return
        if self.assignment is not None and self.assignment.carrying:
            return
        await self._sim_step(sim, MotorCommand(0.0, 0.0, GripperAction.RELEASE))
        self._after_step(sim, None)
        log.info("robot %s put down an object no task carries", self.robot_id)

    def _leased(self, expires_at: datetime | None = None) -> None:
        """A lease was just granted or renewed: note when the next renewal is due."""
        now = self._now_s()
        self._last_heartbeat_wall = time.monotonic()
        expires = expires_at or (self.assignment.lease_expires_at if self.assignment else None)
        # Renew when a third of the lease has passed on the planner's clock.
        self._renew_by = now + (expires.timestamp() - now) / 3.0 if expires else now

    async def _heartbeat(self, *, force: bool = False) -> None:
        if self.assignment is None:
            return
        if (
            not force
            and self._now_s() < self._renew_by
            and time.monotonic() - self._last_heartbeat_wall < self.config.heartbeat_s
        ):
            return
        lease = await self.queue.heartbeat(
            self.robot_id, self.assignment.delivery_id, self.assignment.lease_token
        )
        self._leased(lease.lease_expires_at)
        if lease.paused != self.assignment.paused:
            # Wait arrived (stop now) or was lifted (ask the planner what to run).
            if lease.paused:
                self.assignment = _replace(self.assignment, paused=True)
            else:
                await self._take(
                    await self.queue.claim(self.robot_id, self._believed),
                    previous=self.assignment,
                )

    async def _apply_doors(self, *, force: bool = False) -> None:
        if self._door_wishes is None or self.sim is None:
            return
        poll = self.config.doors_poll_s
        if poll is not None:  # else every step: no clock read
            now = self._now_s()
            if not force and now - self._last_doors < poll:
                return
            self._last_doors = now
        wishes = await self._door_wishes()
        for room, open_ in wishes.items():
            if self._doors.get(room) != open_:
                # Each worker reports a change it learns of, even when another robot of
                # the same office already applied it to the shared world.
                self._doors[room] = open_
                if self.sim.door_open(room) != open_:
                    self.sim.set_door(room, open_)
                log.info(
                    "robot %s: door of %s %s", self.robot_id, room, "opened" if open_ else "closed"
                )
                if self.assignment is not None:
                    await self._report(self.sim, DoorChanged(room, open_, self._believed))

    # ----------------------------------------------------------------------------------
    # assignments

    async def _take(
        self, assignment: Assignment | None, previous: Assignment | None = None
    ) -> None:
        """Adopt the planner's answer: keep the running module, start a new one, or park."""
        self.assignment = assignment
        if assignment is None:
            self.session = None
            return
        self._needs_parking = True  # when this work runs out, park first
        self._parking = None
        if assignment.continues(previous) and self.session is not None:
            return  # same module: keep running it, with the new lease token
        # A new module, or a retry after STUCK: a fresh controller (its stuck count and
        # memory start again, so the retry gets the module's whole stuck limit).
        if self.sim is None:
            raise BrokenInvariant(f"robot {self.robot_id}: an assignment before its body")
        if assignment.module == ModuleName.FIND_OBJECT and not assignment.carrying:
            # The sender has put the parcel under the light of the room it is picked up
            # from (placing is a no-op when a parcel already waits there).  On a retry
            # too: in a shared office another robot may have taken the one waiting.
            room = assignment.from_room or self._believed
            if room in self.world.rooms:
                self.sim.place_parcel(room, claim=f"delivery-{assignment.delivery_id}")
        self.session = ModuleSession(
            self.sim,
            assignment.module,
            assignment.params,
            record=False,
            door_colours=self.world.room_colours(),  # the world's doors, not the default office's
        )
        self._module_steps = 0
        self._module_started_in = self._believed
        self._leased()

    def _now_s(self) -> float:
        # Leases live on the planner's clock (simulated time in experiments), so renewals
        # and door reads are timed by it too; only telemetry is paced by the wall clock.
        return self.clock.now().timestamp()

    def _drop(self) -> None:
        self.assignment = None
        self.session = None

    def _task(self, delivery_id: int) -> TaskStats:
        stats = self.stats.tasks.get(delivery_id)  # every step: no new record unless needed
        if stats is None:
            stats = self.stats.tasks[delivery_id] = TaskStats()
        return stats

    # ----------------------------------------------------------------------------------
    # parking, saving, telemetry

    async def _drive_to_parking(self, sim: RobotBody) -> bool:
        """One step of the park module after the robot's work ran out; False when done.

        Runs only with ``config.park``, once per spell without work (a new assignment
        starts the next spell), for at most ``config.park_budget`` steps.
        """
        if not self.config.park or not self._needs_parking:
            return False
        if self._parking is None:
            self._parking = ModuleSession(
                sim, ModuleName.PARK, record=False, door_colours=self.world.room_colours()
            )
        session = self._parking
        control = session.decide()
        drive = session.apply(control, await self._sim_step(sim, control.command))
        self._after_step(sim, drive)
        self.status = RobotStatus.PARKED
        if drive.status in (ModuleStatus.SUCCEEDED, ModuleStatus.STUCK) or (
            session.steps >= self.config.park_budget
        ):
            self._needs_parking = False
            self._parking = None
        await self._pacer.tick(self.wake)
        return True

    async def _park(self, sim: RobotBody) -> None:
        sim.release()
        if self.status is not RobotStatus.PARKED:
            self.status = RobotStatus.PARKED
            await self._save(sim, with_snapshot=True)
            self._telemetry(sim, None, force=True)

    async def _idle(self, stop: asyncio.Event) -> None:
        if self.sim is not None and time.monotonic() - self._last_state > self.config.state_every_s:
            # A parked robot's row stays fresh: other robots leave it work it is nearer to
            # only while it looks ready to take it (app/scheduler/sharing.py).
            await self._save(self.sim, with_snapshot=False)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self.wake.wait(), timeout=self.config.idle_poll_s)
        if not self.wake.is_set():
            await self._apply_doors()
        if stop.is_set():
            return

    async def _refresh_speed(self) -> None:
        speed = self._speed if isinstance(self._speed, int | float) else await self._speed()
        self._pacer.set_speed(float(speed))

    async def _save(self, sim: RobotBody, *, with_snapshot: bool) -> None:
        state = self._state(sim)
        self._last_state = time.monotonic()
        await self.robots.save(state, self.clock.now(), sim.snapshot() if with_snapshot else None)

    def _state(self, sim: RobotBody) -> RobotState:
        """What the robot's row says of it now."""
        truth = sim.ground_truth()
        control = self.session.last.control if self.session and self.session.last else None
        return RobotState(
            id=self.robot_id,
            status=self.status,
            step=sim.step_count,
            believed_room=self._believed,
            true_room=truth.region,
            x=truth.pose.x,
            y=truth.pose.y,
            heading=truth.pose.heading,
            module=control.module if control else None,
            behaviour=control.behaviour if control else None,
            carrying=self.assignment.delivery_id if self.assignment and truth.holding else None,
        )

    def _telemetry(self, sim: RobotBody, drive: DriveStep | None, *, force: bool = False) -> None:
        if self._publish is None:
            return
        now = time.monotonic()
        if not force and now - self._last_telemetry < 1.0 / self.config.telemetry_hz:
            return
        self._last_telemetry = now
        truth = sim.ground_truth()
        trace = drive.control.trace if drive is not None else None
        assignment = self.assignment
        self._publish(
            RobotTelemetry(
                robot_id=self.robot_id,
                status=self.status,
                step=sim.step_count,
                at=self.clock.now(),
                pose=TelemetryPose(
                    round(truth.pose.x, 1), round(truth.pose.y, 1), round(truth.pose.heading, 4)
                ),
                believed_room=self._believed,
                true_room=truth.region,
                module=drive.control.module if drive else None,
                behaviour=drive.control.behaviour if drive else None,
                reason=drive.control.reason if drive else None,
                carrying=assignment.delivery_id if assignment and truth.holding else None,
                delivery_id=assignment.delivery_id if assignment else None,
                activations={k: round(v, 4) for k, v in trace.activations.items()} if trace else {},
                threshold=round(trace.theta, 4) if trace else None,
                objects=tuple(
                    ObjectMark(round(o.x, 1), round(o.y, 1), o.held) for o in truth.objects
                ),
                doors=dict(truth.doors),
            )
        )


def _step_status(blocked: bool, *, for_doorway: bool) -> RobotStatus:
    """A working step's status: waiting (a module's WAIT behaviour acted) for a doorway
    another robot holds, or at a closed door, or else working."""
    if not blocked:
        return RobotStatus.WORKING
    return RobotStatus.DOORWAY_WAIT if for_doorway else RobotStatus.WAITING_AT_DOOR


def _connection_lost(exc: BaseException) -> bool:
    """The outage test without a storage adapter's own: lost connections and timeouts."""
    return isinstance(exc, ConnectionError | TimeoutError)


def _replace(assignment: Assignment, **changes: Any) -> Assignment:
    from dataclasses import replace

    return replace(assignment, **changes)


async def _sleep_or_stop(stop: asyncio.Event, seconds: float) -> None:
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(stop.wait(), timeout=seconds)
