"""Run a task file to the end through the real planner, queue, worker and simulator.

This is what ``errand simulate`` and the experiments use: a temporary SQLite database
migrated like production and the process :mod:`app.bootstrap` builds on it — the
:class:`~app.scheduler.service.QueueService` with its Eq (3)–(5), the
:class:`~app.robot.worker.RobotWorker` driving the behaviour modules on the simulator —
with a :class:`~app.core.clock.ManualClock` advanced by one control step (64 ms) per
step, so deadlines given in steps mean the same thing they do in the paper.

Task files are JSON::

    {"start": {"room": "corridor"} | {"x": mm, "y": mm, "heading": rad},
     "tasks": [{"order": 1, "from": "room2", "to": "room1", "deadline_steps": 3000}, …],
     "doors": [{"step": 0, "room": "room1", "open": false}, …]}      # optional
"""

from __future__ import annotations

import asyncio
import json
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from app import bootstrap
from app.container import Container
from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings, Settings
from app.core.roles import Role
from app.db import migrate
from app.robot.body import RobotBody
from app.robot.fleet import Fleet
from app.robot.sim import Pose, Simulator
from app.robot.worker import TaskStats, WorkerConfig, WorkerStats
from app.robot.world import World, load_world
from app.scheduler.model import Actor, DeliveryStatus
from app.scheduler.service import QueueService

STEP_S = 0.064
T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


class TaskFileError(ValueError):
    """A task file that cannot be run; the message names the problem and where."""


@dataclass(frozen=True, slots=True)
class TaskSpec:
    """One delivery of a task file; ``deadline_steps`` counts from step 0."""

    order: int
    from_room: str
    to_room: str
    deadline_steps: int


@dataclass(frozen=True, slots=True)
class DoorEvent:
    """A scheduled door change: at ``step``, ``room``'s door opens or closes."""

    step: int
    room: str
    open: bool


@dataclass(frozen=True, slots=True)
class Scenario:
    """What to run: where the robot starts, the deliveries, and door changes."""

    start: str | Pose
    tasks: tuple[TaskSpec, ...]
    doors: tuple[DoorEvent, ...] = ()
    description: str = ""


def parse_scenario(data: Mapping[str, Any], world: World, *, source: str = "tasks") -> Scenario:
    """Validate a task file's content against ``world``; :class:`TaskFileError` if wrong."""
    rooms = set(world.rooms)
    raw_start = data.get("start", {"room": "corridor"})
    start: str | Pose
    if isinstance(raw_start, Mapping) and "room" in raw_start:
        names = {s.name for s in world.starts}
        if raw_start["room"] not in names:
            raise TaskFileError(f"{source}: start.room {raw_start['room']!r} is not a start pose")
        start = str(raw_start["room"])
    elif isinstance(raw_start, Mapping) and {"x", "y"} <= set(raw_start):
        start = Pose(
            float(raw_start["x"]), float(raw_start["y"]), float(raw_start.get("heading", 0))
        )
    else:
        raise TaskFileError(f"{source}: start must be {{'room': …}} or {{'x', 'y', 'heading'}}")
    raw_tasks = data.get("tasks")
    if not isinstance(raw_tasks, list) or not raw_tasks:
        raise TaskFileError(f"{source}: 'tasks' must be a non-empty list")
    tasks = []
    for i, raw in enumerate(raw_tasks):
        where = f"{source}: tasks[{i}]"
        try:
            spec = TaskSpec(
                int(raw.get("order", i + 1)),
                str(raw["from"]),
                str(raw["to"]),
                int(raw["deadline_steps"]),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise TaskFileError(f"{where}: needs from, to and deadline_steps ({exc})") from None
        for name, room in (("from", spec.from_room), ("to", spec.to_room)):
            if room not in rooms:
                raise TaskFileError(f"{where}.{name}: unknown room {room!r}")
        if spec.from_room == spec.to_room:
            raise TaskFileError(f"{where}: from and to are the same room")
        if spec.deadline_steps <= 0:
            raise TaskFileError(f"{where}.deadline_steps: must be positive")
        tasks.append(spec)
    doors = []
    for i, raw in enumerate(data.get("doors", [])):
        try:
            event = DoorEvent(int(raw["step"]), str(raw["room"]), bool(raw["open"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise TaskFileError(f"{source}: doors[{i}]: needs step, room, open ({exc})") from None
        if event.room not in rooms:
            raise TaskFileError(f"{source}: doors[{i}].room: unknown room {event.room!r}")
        doors.append(event)
    tasks.sort(key=lambda t: t.order)
    return Scenario(
        start,
        tuple(tasks),
        tuple(sorted(doors, key=lambda d: d.step)),
        str(data.get("description", "")),
    )


def load_scenario(path: Path, world: World) -> Scenario:
    """Read and validate a task file."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise TaskFileError(f"{path}: {exc}") from None
    if not isinstance(data, Mapping):
        raise TaskFileError(f"{path}: the top level must be an object")
    return parse_scenario(data, world, source=str(path))


@dataclass
class TaskResult:
    """How one delivery went (steps are control steps)."""

    order: int
    from_room: str
    to_room: str
    deadline_steps: int
    status: str
    delivered: bool
    late: bool
    steps: int
    done_step: int | None
    failure_reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "order": self.order,
            "from": self.from_room,
            "to": self.to_room,
            "deadline_steps": self.deadline_steps,
            "status": self.status,
            "delivered": self.delivered,
            "late": self.late,
            "steps": self.steps,
            "done_step": self.done_step,
            "failure_reason": self.failure_reason,
        }


@dataclass
class RunResult:
    """The outcome of a run, with what the figures need."""

    total_steps: int
    tasks: list[TaskResult]
    stats: WorkerStats
    sim: Simulator
    energy: float
    collisions: int
    completed: bool
    trail: list[tuple[float, float]] = field(default_factory=list)
    wall_s: float = 0.0
    """Wall-clock seconds the robot loop ran (set-up excluded)."""

    @property
    def delivered(self) -> int:
        return sum(t.delivered for t in self.tasks)

    @property
    def deadlines_met(self) -> int:
        return sum(t.delivered and not t.late for t in self.tasks)

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` of ``errand simulate``."""
        return {
            "delivered": self.delivered,
            "total": len(self.tasks),
            "total_steps": self.total_steps,
            "deadlines_met": self.deadlines_met,
            "energy": round(self.energy, 3),
            "collisions": self.collisions,
            "switches": self.stats.switches,
            "tasks": [t.to_json() for t in self.tasks],
        }


async def run_scenario(
    scenario: Scenario,
    *,
    seed: int = 1,
    mode: PlannerMode = PlannerMode.OPTIMISE,
    world: World | None = None,
    step_limit: int = 30_000,
    database_url: str | None = None,
    planner: PlannerSettings | None = None,
    speed: float = 0.0,
    observe: Callable[[Simulator, int], None] | None = None,
) -> RunResult:
    """Run every task of ``scenario`` to a terminal state (or ``step_limit``).

    ``speed`` 0 runs as fast as possible; 1 paces the robot at real time.  ``observe``
    is called after every step with the simulator and the step number (for metrics;
    it must not change the simulation).
    """
    world = world or load_world()
    with tempfile.TemporaryDirectory(prefix="errand-sim-") as tmp:
        url = database_url or f"sqlite+aiosqlite:///{Path(tmp) / 'sim.db'}"
        await asyncio.to_thread(migrate.upgrade, url)
        office = _office(url, world, seed, mode, planner)
        try:
            return await _run(scenario, office, step_limit, speed, observe)
        finally:
            await office.close()


def _office(
    url: str, world: World, seed: int, mode: PlannerMode, planner: PlannerSettings | None
) -> Container:
    """The process of a run: the office on ``url``, time on a clock that starts at T0.

    The clock is a :class:`ManualClock`, advanced one control step (64 ms) per step.
    """
    settings = Settings(
        database_url=url,
        seed=seed,
        run_worker=False,
        planner=(planner or PlannerSettings()).model_copy(update={"mode": mode, "step_s": STEP_S}),
    )
    return bootstrap.build(settings, clock=ManualClock(T0), world=world)


def _manual_clock(office: Container) -> ManualClock:
    clock = office.clock
    assert isinstance(clock, ManualClock)  # as _office made it
    return clock


def _worker_config(robot_id: str) -> WorkerConfig:
    # doors at every step (the scenario's schedule is in steps); snapshots rarely
    return WorkerConfig(robot_id=robot_id, step_s=STEP_S, doors_poll_s=None, save_every=1000)


async def _run(
    scenario: Scenario,
    office: Container,
    step_limit: int,
    speed: float = 0.0,
    observe: Callable[[Simulator, int], None] | None = None,
) -> RunResult:
    actor, ids = await _submit_tasks(scenario, office)
    clock = _manual_clock(office)
    doors = {d.room: d.open for d in office.world.doors}
    schedule = list(scenario.doors)
    stop = asyncio.Event()

    # The run's own simulator, so that metrics and figures can read its ground truth.
    sim = Simulator(office.world, seed=office.settings.seed, start=scenario.start)

    def on_step(_body: RobotBody, step: int) -> None:
        if observe is not None:
            observe(sim, step)
        if step >= step_limit:
            stop.set()

    async def door_wishes() -> dict[str, bool]:
        step = worker.sim.step_count if worker.sim is not None else 0
        while schedule and schedule[0].step <= step:
            event = schedule.pop(0)
            doors[event.room] = event.open
        return dict(doors)

    worker = bootstrap.build_worker(
        office,
        config=_worker_config("r1"),
        start=scenario.start,
        speed=speed,
        door_wishes=door_wishes,
        telemetry=False,
        advance_time=clock.advance,
        on_step=on_step,
        sim=sim,
    )
    await worker.load()
    # Scheduled changes at step 0 hold before the robot moves.
    await door_wishes()
    for room, open_ in doors.items():
        sim.set_door(room, open_)
    started = time.perf_counter()
    stats = await worker.run(stop, until_idle=True)
    wall_s = time.perf_counter() - started

    results = await _task_results(office.queue, actor, ids, stats.tasks)
    truth = sim.ground_truth()
    return RunResult(
        total_steps=sim.step_count,
        tasks=sorted(results, key=lambda r: r.order),
        stats=stats,
        sim=sim,
        energy=truth.energy,
        collisions=truth.collisions,
        completed=all(r.status in {"done", "failed", "cancelled"} for r in results),
        trail=list(sim.trail),
        wall_s=wall_s,
    )


async def _submit_tasks(scenario: Scenario, office: Container) -> tuple[Actor, dict[int, TaskSpec]]:
    """Every task of ``scenario`` submitted at step 0, by an operator named simulator."""
    user = await office.accounts.create_user("simulator", "simulator-password", Role.OPERATOR)
    actor = Actor(user.id, user.role)
    ids: dict[int, TaskSpec] = {}
    for task in scenario.tasks:
        view = await office.queue.submit(
            actor,
            from_room=task.from_room,
            to_room=task.to_room,
            deadline=T0 + timedelta(seconds=task.deadline_steps * STEP_S),
        )
        ids[view.id] = task
    return actor, ids


async def _task_results(
    queue: QueueService,
    actor: Actor,
    ids: Mapping[int, TaskSpec],
    stats: Mapping[int, TaskStats],
) -> list[TaskResult]:
    """How each task ended; delivered = done and its parcel lies in the destination."""
    results = []
    for delivery_id, task in ids.items():
        view = await queue.get(actor, delivery_id)
        tstats = stats.get(delivery_id)
        done = view.status is DeliveryStatus.DONE
        results.append(
            TaskResult(
                order=task.order,
                from_room=task.from_room,
                to_room=task.to_room,
                deadline_steps=task.deadline_steps,
                status=view.status.value,
                delivered=done and tstats is not None and tstats.delivered_region == task.to_room,
                late=view.late,
                steps=tstats.steps if tstats else 0,
                done_step=tstats.done_step if tstats else None,
                failure_reason=view.failure_reason,
            )
        )
    return results


@dataclass
class FleetResult:
    """A run of several robots in one office."""

    total_steps: int
    tasks: list[TaskResult]
    stats: dict[str, WorkerStats]

    @property
    def delivered(self) -> int:
        return sum(t.delivered for t in self.tasks)

    @property
    def deliveries_per_hour(self) -> float:
        """Delivered tasks per simulated hour (steps × 64 ms)."""
        return self.delivered / (self.total_steps * STEP_S / 3600.0) if self.total_steps else 0.0


FLEET_STARTS = ("corridor_west", "corridor_east", "corridor", "room3")


async def run_fleet_scenario(
    scenario: Scenario,
    robots: int,
    *,
    seed: int = 1,
    mode: PlannerMode = PlannerMode.OPTIMISE,
    world: World | None = None,
    step_limit: int = 30_000,
) -> FleetResult:
    """Run ``scenario`` with ``robots`` robots sharing one office (starts: FLEET_STARTS)."""
    if not 1 <= robots <= len(FLEET_STARTS):
        raise ValueError(f"robots must be 1..{len(FLEET_STARTS)}")
    world = world or load_world()
    with tempfile.TemporaryDirectory(prefix="errand-fleet-") as tmp:
        url = f"sqlite+aiosqlite:///{Path(tmp) / 'fleet.db'}"
        await asyncio.to_thread(migrate.upgrade, url)
        office = _office(url, world, seed, mode, None)
        try:
            actor, ids = await _submit_tasks(scenario, office)
            clock = _manual_clock(office)
            fleet = Fleet(
                world, seed=seed, robots={f"r{k + 1}": FLEET_STARTS[k] for k in range(robots)}
            )
            stop = asyncio.Event()

            def advance(_dt: float) -> None:
                # one tick is one step for every robot: time follows the office's step count
                target = T0 + timedelta(seconds=fleet.step_count * STEP_S)
                if target > clock.now():
                    clock.set(target)

            def on_step(_body: RobotBody, step: int) -> None:
                if step >= step_limit:
                    stop.set()

            workers = [
                bootstrap.build_worker(
                    office,
                    config=_worker_config(rid),
                    sim=fleet.robot(rid),
                    speed=0.0,
                    door_wishes=None,
                    telemetry=False,
                    advance_time=advance,
                    on_step=on_step,
                )
                for rid in fleet.robot_ids
            ]
            all_stats = await asyncio.gather(*(w.run(stop, until_idle=True) for w in workers))
            merged: dict[int, TaskStats] = {}
            for worker_stats in all_stats:
                for delivery_id, t in worker_stats.tasks.items():
                    mine = merged.setdefault(delivery_id, TaskStats())
                    mine.steps += t.steps
                    mine.object_name = t.object_name or mine.object_name
                    mine.delivered_region = t.delivered_region or mine.delivered_region
                    mine.done_step = t.done_step or mine.done_step
            results = await _task_results(office.queue, actor, ids, merged)
            return FleetResult(
                total_steps=fleet.step_count,
                tasks=sorted(results, key=lambda r: r.order),
                stats={w.robot_id: st for w, st in zip(workers, all_stats, strict=True)},
            )
        finally:
            await office.close()


def format_table(result: RunResult) -> str:
    """A plain-text table of a run, for the terminal."""
    lines = ["order  from   to     steps  done@   status     delivered  late"]
    for t in result.tasks:
        lines.append(
            f"{t.order:>5}  {t.from_room:<6} {t.to_room:<6} {t.steps:>5}  "
            f"{t.done_step if t.done_step is not None else '-':>5}   {t.status:<10} "
            f"{'yes' if t.delivered else 'no':<10} {'yes' if t.late else 'no'}"
        )
    lines.append(
        f"total: {result.total_steps} steps, {result.delivered}/{len(result.tasks)} delivered, "
        f"{result.deadlines_met} deadlines met, {result.stats.switches} switches"
    )
    return "\n".join(lines)


def tasks_from_pairs(pairs: Sequence[tuple[str, str]], deadline_steps: int = 5000) -> Scenario:
    """A scenario from ``(from, to)`` pairs, all due at ``deadline_steps``."""
    return Scenario(
        "corridor",
        tuple(TaskSpec(i + 1, a, b, deadline_steps) for i, (a, b) in enumerate(pairs)),
    )
