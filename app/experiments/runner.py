"""Run a task file to the end through the real planner, queue, worker and simulator.

This is what ``errand simulate`` and the experiments use: a temporary SQLite database
migrated like production and the process :mod:`app.bootstrap` builds on it — the
:class:`~app.scheduler.service.QueueService` with its Eq (3)–(5), the
:class:`~app.robot.worker.RobotWorker` driving the behaviour modules on the simulator —
with a :class:`~app.core.clock.ManualClock` advanced by one control step (64 ms) per
step, so deadlines given in steps mean the same thing they do in the paper.

Every run gets its own database file, a copy of a template that is migrated, and given
the operator who submits the tasks (through the accounts service), once per process.
A run can instead start on a copy of another database — :func:`warm_database`'s, which
has learned travel costs from earlier deliveries (``--estimates warm``).

Task files are JSON::

    {"start": {"room": "corridor"} | {"x": mm, "y": mm, "heading": rad},
     "tasks": [{"order": 1, "from": "room2", "to": "room1", "deadline_steps": 3000}, …],
     "doors": [{"step": 0, "room": "room1", "open": false}, …]}      # optional
"""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import json
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from enum import StrEnum
from pathlib import Path
from typing import Any

from app import bootstrap
from app.container import Container
from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings, Settings
from app.core.roles import Role
from app.db import migrate
from app.robot.body import RobotBody
from app.robot.driver import random_task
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
    delivery_id: int | None = None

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


class Estimates(StrEnum):
    """How a run's travel-cost estimates start."""

    COLD = "cold"
    """A fresh database: the map prior only."""
    WARM = "warm"
    """A copy of :func:`warm_database`: learned from earlier random deliveries."""


OPERATOR = "simulator"
OPERATOR_PASSWORD = "simulator-password"
"""The operator who submits a run's tasks (in the run's own temporary database only)."""

WARM_UP_DELIVERIES = 30
"""Random deliveries a warm database has learned from."""
WARM_UP_SEED_OFFSET = 1000
"""A warm-up for seed ``s`` runs on seed ``s + 1000``: another seed than the runs it warms."""
WARM_UP_TASK_SEED = 100_000
"""Its room pairs are ``random_task`` seeds from here (the random experiment uses 0 …)."""

TERMINAL = frozenset({"done", "failed", "cancelled"})

_files: tempfile.TemporaryDirectory[str] | None = None
_folder: Path | None = None
_template: Path | None = None
_warm: dict[tuple[int, int, int], tuple[World, Path]] = {}


def scratch_folder() -> Path:
    """A folder for this process's template and warm databases (removed at exit)."""
    global _files, _folder
    if _folder is None:
        _files = tempfile.TemporaryDirectory(prefix="errand-runs-")
        _folder = Path(_files.name)
    return _folder


def use_scratch_folder(parent: Path, template: Path | None = None) -> Path:
    """Keep this process's template and warm databases in a new folder inside ``parent``.

    For a pool process, which ends without running exit hooks: the process that
    started it removes ``parent``.  ``template``: another process's
    :func:`template_database`, to copy instead of making one.
    """
    global _folder, _template
    _folder = Path(tempfile.mkdtemp(prefix="run-", dir=parent))
    _template = template
    _warm.clear()
    return _folder


def copy_database(source: Path, target: Path) -> None:
    """Copy an SQLite database that no connection has open (with its WAL, if any)."""
    shutil.copyfile(source, target)
    for suffix in ("-wal",):
        extra = source.with_name(source.name + suffix)
        if extra.exists():
            shutil.copyfile(extra, target.with_name(target.name + suffix))


def _sqlite_url(path: Path) -> str:
    return f"sqlite+aiosqlite:///{path}"


async def template_database() -> Path:
    """A database migrated to head with the run's operator, made once per process."""
    global _template
    if _template is None:
        path = scratch_folder() / "template.db"
        url = _sqlite_url(path)
        await asyncio.to_thread(migrate.upgrade, url)
        office = _office(url, load_world(), 1, PlannerMode.OFF, None)
        try:
            await office.accounts.create_user(OPERATOR, OPERATOR_PASSWORD, Role.OPERATOR)
        finally:
            await office.close()
        _template = path
    return _template


async def warm_database(world: World, seed: int, deliveries: int = WARM_UP_DELIVERIES) -> Path:
    """A database that learned travel costs from ``deliveries`` random deliveries.

    They run once per world and seed in a process, on seed ``seed + 1000``, from the
    corridor, without sequence adjustment, each between a random pair of rooms; they
    all end (done, failed or cancelled), so a run started on a copy of this database
    has none of them open.  The robot is left without a believed room, as a fresh
    database's robot is.  Copy the file (:func:`copy_database`); never run on it.
    """
    key = (id(world), seed, deliveries)
    hit = _warm.get(key)
    if hit is not None and hit[0] is world:
        return hit[1]
    path = scratch_folder() / f"warm-{seed}-{deliveries}-{len(_warm)}.db"
    copy_database(await template_database(), path)
    pairs = [random_task(world, WARM_UP_TASK_SEED + 30 * seed + i)[1:] for i in range(deliveries)]
    scenario = Scenario(
        "corridor",
        tuple(TaskSpec(i + 1, a, b, 1_000_000) for i, (a, b) in enumerate(pairs)),
        description=f"warm-up of seed {seed}",
    )
    office = _office(_sqlite_url(path), world, seed + WARM_UP_SEED_OFFSET, PlannerMode.OFF, None)
    try:
        result = await _run(scenario, office, step_limit=2000 * max(deliveries, 1))
        actor = await _operator(office)
        for task in result.tasks:
            if task.status not in TERMINAL and task.delivery_id is not None:
                await office.queue.cancel(actor, task.delivery_id)
        for state in await office.robots.all():
            forgotten = dataclasses.replace(state, believed_room=None, true_room=None)
            await office.robots.save(forgotten, office.clock.now())
    finally:
        await office.close()
    _warm[key] = (world, path)
    return path


async def run_scenario(
    scenario: Scenario,
    *,
    seed: int = 1,
    mode: PlannerMode = PlannerMode.OPTIMISE,
    world: World | None = None,
    step_limit: int = 30_000,
    database_url: str | None = None,
    start_from: Path | None = None,
    planner: PlannerSettings | None = None,
    speed: float = 0.0,
    observe: Callable[[Simulator, int], None] | None = None,
) -> RunResult:
    """Run every task of ``scenario`` to a terminal state (or ``step_limit``).

    The run has its own temporary database: a copy of ``start_from`` (an SQLite file at
    the schema's head, e.g. :func:`warm_database`), by default of a fresh one; or, given
    ``database_url``, that database (migrated first).  ``speed`` 0 runs as fast as
    possible; 1 paces the robot at real time.  ``observe`` is called after every step
    with the simulator and the step number (for metrics; it must not change the
    simulation).
    """
    world = world or load_world()
    with tempfile.TemporaryDirectory(prefix="errand-sim-") as tmp:
        if database_url is not None:
            url = database_url
            await asyncio.to_thread(migrate.upgrade, url)
        else:
            path = Path(tmp) / "sim.db"
            copy_database(start_from or await template_database(), path)
            url = _sqlite_url(path)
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


def _worker_config(robot_id: str, *, park: bool = False) -> WorkerConfig:
    # doors at every step (the scenario's schedule is in steps); snapshots rarely
    return WorkerConfig(
        robot_id=robot_id, step_s=STEP_S, doors_poll_s=None, save_every=1000, park=park
    )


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
    # What exists before the robot moves (modules, world, the process's earlier
    # results) lives through the run: the collector's full passes skip it.  A full pass
    # over it took 120 ms of a 600 ms delivery, and more in a process with many results.
    gc.freeze()
    try:
        stats = await worker.run(stop, until_idle=True)
    finally:
        gc.unfreeze()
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


async def _operator(office: Container) -> Actor:
    """The operator named simulator: the template's, or made now in another database."""
    for user in await office.accounts.list_users():
        if user.username == OPERATOR:
            return Actor(user.id, user.role)
    user = await office.accounts.create_user(OPERATOR, OPERATOR_PASSWORD, Role.OPERATOR)
    return Actor(user.id, user.role)


async def _submit_tasks(scenario: Scenario, office: Container) -> tuple[Actor, dict[int, TaskSpec]]:
    """Every task of ``scenario`` submitted at step 0, by the operator named simulator."""
    actor = await _operator(office)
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
                failure_reason=view.delivery.failure_reason,
                delivery_id=delivery_id,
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
    door_reservations: bool | None = None,
    park: bool = False,
) -> FleetResult:
    """Run ``scenario`` with ``robots`` robots sharing one office (starts: FLEET_STARTS);
    ``door_reservations``: whether the robots reserve doorways (default: with several
    robots; see :class:`~app.robot.fleet.Fleet`); ``park``: robots out of work park
    (``WorkerConfig.park``) before they stop."""
    if not 1 <= robots <= len(FLEET_STARTS):
        raise ValueError(f"robots must be 1..{len(FLEET_STARTS)}")
    world = world or load_world()
    with tempfile.TemporaryDirectory(prefix="errand-fleet-") as tmp:
        path = Path(tmp) / "fleet.db"
        copy_database(await template_database(), path)
        url = _sqlite_url(path)
        office = _office(url, world, seed, mode, None)
        try:
            actor, ids = await _submit_tasks(scenario, office)
            clock = _manual_clock(office)
            fleet = Fleet(
                world,
                seed=seed,
                robots={f"r{k + 1}": FLEET_STARTS[k] for k in range(robots)},
                door_reservations=door_reservations,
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
                    config=_worker_config(rid, park=park),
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
