"""The step-level glue between a behaviour controller and the simulator.

One :meth:`ModuleSession.step` is one control cycle: the percept the simulator's last
step produced goes into the controller, the controller's command goes into
:meth:`Simulator.step`.  Nothing here blocks, sleeps or reads a clock; pacing belongs
to the caller (the robot worker, the experiments).

Four levels, each built on the one before:

* :class:`ModuleSession` — one module (with its common helpers) on one simulator, one
  step at a time; the worker uses it so it can interleave check events, telemetry and
  feedback between steps;
* :func:`run_module` — a session run until its module SUCCEEDS, reports STUCK, or the
  step budget is spent;
* :func:`run_sequence` — a module sequence such as the default library's *deliver*
  (:func:`delivery_calls`) or *go* (:func:`go_calls`), read from
  :data:`~app.core.default_library.DEFAULT_LIBRARY`, one module after the other within
  one shared budget;
* :func:`run_fleet` / :func:`deliver_fleet` — a sequence for each of several robots
  of one :class:`~app.robot.fleet.Fleet`, all advancing together, tick by tick
  (:class:`ModuleRunner` and :class:`SequenceRunner` are the runs one cycle at a
  time, split into ``decide`` and ``apply`` so one loop can drive many robots).

Every run keeps a :data:`TimelineRow` per step — plain tuples, so thousands of steps
cost little — for the paper's Fig. 10 (module and behaviour sequences over steps, with
the believed and the true region).

:func:`deliver` runs one delivery as a user sees it (parcel placed, judged by ground
truth); :func:`random_task` gives the seeded random-start deliveries.
``bench/driving.py`` measures all room pairs and random starts (``docs/BEHAVIOUR.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from app.behaviour import ControlStep, ModuleController, ModuleStatus, create_controller
from app.core.default_library import DEFAULT_LIBRARY
from app.core.modules import ModuleName
from app.robot.body import LocalBody, RobotBody
from app.robot.fleet import Fleet
from app.robot.khepera import KHEPERA_II
from app.robot.sim import Pose, StepResult
from app.robot.world import World, point_segment_distance
from app.scheduler.library import expand, parse_definition

TimelineRow = tuple[int, str, str | None, str | None, str | None]
"""One step of a timeline: ``(step, module, behaviour, believed room, true region)``.

``step`` is the simulator's step count after the cycle; ``module`` / ``behaviour`` are
who acted (``behaviour`` is ``None`` on the stop that reports success); the believed
room is the room tracker's, the true region is ground truth (``None`` in a doorway).
"""

SequenceItem = tuple[str, Mapping[str, str]]
"""One entry of a module sequence: a module name and its parameters, rooms filled in."""


class RunOver(RuntimeError):
    """A module run or a sequence was driven on after it ended: the caller's bug (it
    asks :attr:`ModuleRunner.done` / :attr:`SequenceRunner.done` first)."""


class RunOutcome(StrEnum):
    """How a module run (or a sequence run) ended."""

    SUCCEEDED = "succeeded"
    """The module's goal was reached (for a sequence: every module's, in order)."""
    STUCK = "stuck"
    """The module reported STUCK (no progress for its ``stuck_after`` steps)."""
    EXHAUSTED = "exhausted"
    """The step budget was spent first (waiting at a closed door ends this way)."""


@dataclass(frozen=True, slots=True)
class DriveStep:
    """One control cycle's record.

    ``step`` is the simulator's step count after the cycle (1 for the first step of a
    fresh simulator); ``control`` is what the controller chose (module, behaviour,
    status, trace, reason); ``result`` is what the simulator did (percept, grip, bump).
    """

    step: int
    control: ControlStep
    result: StepResult

    @property
    def status(self) -> ModuleStatus:
        """The specific module's status after this step."""
        return self.control.status


class ModuleSession:
    """One module (with its common helpers) driving one robot, step by step.

    ``module`` and ``params`` are what the planner's sequence lists (for example
    ``ModuleName.GO_TO_ROOM, {"room": "room1"}``); ``door_colours`` (room → colour) is
    what the robot knows of its office, by default the simulator's world's doors;
    ``options`` go to :func:`~app.behaviour.create_controller` as well (``config=``,
    ``engine_config=``).  Unknown modules or wrong parameters raise as the registry
    does.  The controller is reset on construction.  With ``record`` each step appends
    a :data:`TimelineRow` to :attr:`timeline`.

    The session owns no simulator state: several sessions may drive the same
    simulator one after another (a sequence), and the simulator may be changed
    between steps (doors, parcels).
    """

    def __init__(
        self,
        sim: RobotBody,
        module: str,
        params: Mapping[str, str] | None = None,
        *,
        record: bool = True,
        door_colours: Mapping[str, str] | None = None,
        **options: Any,
    ) -> None:
        self.sim = sim
        self.module = module
        self.params: dict[str, str] = dict(params or {})
        kwargs: dict[str, Any] = {**self.params, **options}
        self.controller: ModuleController = create_controller(
            module,
            door_colours=sim.world.room_colours() if door_colours is None else door_colours,
            **kwargs,
        )
        self.controller.reset()
        self.record = record
        self.timeline: list[TimelineRow] = []
        self.steps = 0
        self.last: DriveStep | None = None

    @property
    def status(self) -> ModuleStatus | None:
        """The specific module's status after the last step (``None`` before the first)."""
        return None if self.last is None else self.last.status

    def step(self) -> DriveStep:
        """Run exactly one control cycle and return its record; never blocks.

        Only for a robot that steps at once (a :class:`~app.robot.body.LocalBody`);
        others are driven with :meth:`decide`, their own step and :meth:`apply`.  The
        controller sees the percept the robot's previous step produced (not a fresh
        reading: a percept is computed once per step).
        """
        if not isinstance(self.sim, LocalBody):
            raise TypeError("this robot steps asynchronously: use decide() and apply()")
        control = self.decide()
        return self.apply(control, self.sim.step(control.command))

    def decide(self) -> ControlStep:
        """The first half of a cycle: the controller's choice on the latest percept.

        Hand ``control.command`` to the simulator (or submit it to a fleet's tick),
        then give the step's result to :meth:`apply`.
        """
        return self.controller.step(self.sim.percept())

    def apply(self, control: ControlStep, result: StepResult) -> DriveStep:
        """The second half of a cycle: record what the step with ``control`` produced."""
        sim = self.sim
        self.steps += 1
        drive = DriveStep(result.step, control, result)
        self.last = drive
        if self.record:
            pose = sim.pose()
            self.timeline.append(
                (
                    result.step,
                    control.module,
                    control.behaviour,
                    result.percept.believed_room,
                    sim.world.region_at(pose.x, pose.y),
                )
            )
        return drive


@dataclass(frozen=True, slots=True)
class ModuleRun:
    """The result of :func:`run_module`.

    ``steps`` is the number of control cycles used; ``outcome`` how it ended;
    ``status`` the module's status in its last step; ``blocked_steps`` how many of the
    steps were spent waiting at a closed door; ``held`` the id of the object in the
    gripper when the run ended (ground truth, for metrics: which parcel find_object
    picked up); ``timeline`` one row per step.
    """

    module: str
    params: Mapping[str, str]
    steps: int
    outcome: RunOutcome
    status: ModuleStatus | None
    blocked_steps: int
    held: str | None
    timeline: tuple[TimelineRow, ...]

    @property
    def succeeded(self) -> bool:
        """Whether the module's goal was reached."""
        return self.outcome is RunOutcome.SUCCEEDED


@dataclass(frozen=True, slots=True)
class SequenceRun:
    """The result of :func:`run_sequence`: every module run, in order, until one failed."""

    runs: tuple[ModuleRun, ...]
    outcome: RunOutcome
    calls: int

    @property
    def steps(self) -> int:
        """Control cycles used by the whole sequence."""
        return sum(run.steps for run in self.runs)

    @property
    def succeeded(self) -> bool:
        """Whether every module in the sequence reached its goal."""
        return self.outcome is RunOutcome.SUCCEEDED and len(self.runs) == self.calls

    @property
    def timeline(self) -> tuple[TimelineRow, ...]:
        """The modules' timelines joined, one row per step."""
        return tuple(row for run in self.runs for row in run.timeline)


class ModuleRunner:
    """:func:`run_module` one cycle at a time: for loops that drive several robots.

    Each cycle is :meth:`decide` (the command to execute) and then :meth:`apply` (the
    step's result); :attr:`done` tells when the run is over and :attr:`result` is
    then its :class:`ModuleRun`.  Arguments as for :func:`run_module`.
    """

    def __init__(
        self,
        sim: LocalBody,
        module: str,
        params: Mapping[str, str] | None = None,
        *,
        budget: int,
        stop_on_stuck: bool = True,
        record: bool = True,
        **options: Any,
    ) -> None:
        if budget < 0:
            raise ValueError(f"budget must be >= 0, got {budget}")
        self.sim = sim
        self.session = ModuleSession(sim, module, params, record=record, **options)
        self.budget = budget
        self.stop_on_stuck = stop_on_stuck
        self._outcome = RunOutcome.EXHAUSTED
        self._blocked = 0
        self.result: ModuleRun | None = None
        if budget == 0:
            self._finish()

    @property
    def done(self) -> bool:
        """Whether the run is over (its goal reached, stuck, or its budget spent)."""
        return self.result is not None

    def decide(self) -> ControlStep:
        """The controller's choice for the next cycle (only while not :attr:`done`)."""
        if self.result is not None:
            raise RunOver("the module run is over")
        return self.session.decide()

    def apply(self, control: ControlStep, result: StepResult) -> DriveStep:
        """Record the cycle's result and decide whether the run is over."""
        drive = self.session.apply(control, result)
        status = drive.status
        if status is ModuleStatus.SUCCEEDED:
            self._outcome = RunOutcome.SUCCEEDED
            self._finish()
        elif status is ModuleStatus.STUCK and self.stop_on_stuck:
            self._outcome = RunOutcome.STUCK
            self._finish()
        else:
            if status is ModuleStatus.BLOCKED:
                self._blocked += 1
            if self.session.steps >= self.budget:
                self._finish()
        return drive

    def step(self) -> DriveStep:
        """One whole cycle on the runner's own simulator."""
        control = self.decide()
        return self.apply(control, self.sim.step(control.command))

    def _finish(self) -> None:
        session = self.session
        self.result = ModuleRun(
            module=session.module,
            params=dict(session.params),
            steps=session.steps,
            outcome=self._outcome,
            status=session.status,
            blocked_steps=self._blocked,
            held=self.sim.held_object(),
            timeline=tuple(session.timeline),
        )


def run_module(
    sim: LocalBody,
    module: str,
    params: Mapping[str, str] | None = None,
    *,
    budget: int,
    stop_on_stuck: bool = True,
    record: bool = True,
    **options: Any,
) -> ModuleRun:
    """Run ``module`` on ``sim`` until it succeeds, is stuck, or ``budget`` steps are used.

    A module whose goal already holds succeeds in one step (the stop that reports it).
    With ``stop_on_stuck`` False a STUCK report does not end the run (the module keeps
    acting, as the controller allows).  ``budget`` must be ≥ 0.
    """
    runner = ModuleRunner(
        sim, module, params, budget=budget, stop_on_stuck=stop_on_stuck, record=record, **options
    )
    while runner.result is None:
        runner.step()
    return runner.result


class SequenceRunner:
    """:func:`run_sequence` one cycle at a time (see :class:`ModuleRunner`).

    Between cycles :attr:`done` tells whether the sequence is over and :attr:`result`
    is then its :class:`SequenceRun`.  Arguments as for :func:`run_sequence`.
    """

    def __init__(
        self,
        sim: LocalBody,
        calls: Sequence[SequenceItem],
        *,
        budget: int,
        stop_on_stuck: bool = True,
        record: bool = True,
        **options: Any,
    ) -> None:
        if budget < 0:
            raise ValueError(f"budget must be >= 0, got {budget}")
        self.sim = sim
        self.calls = list(calls)
        self._left = budget
        self._kwargs: dict[str, Any] = {"stop_on_stuck": stop_on_stuck, "record": record}
        self._options = options
        self._runs: list[ModuleRun] = []
        self._outcome = RunOutcome.SUCCEEDED
        self._current: ModuleRunner | None = None
        self.result: SequenceRun | None = None
        self._advance()

    @property
    def done(self) -> bool:
        """Whether the sequence is over."""
        return self.result is not None

    @property
    def module(self) -> str | None:
        """The module running now (``None`` when the sequence is over)."""
        return None if self._current is None else self._current.session.module

    def decide(self) -> ControlStep:
        """The running module's choice for the next cycle (only while not :attr:`done`)."""
        if self._current is None:
            raise RunOver("the sequence is over")
        return self._current.decide()

    def apply(self, control: ControlStep, result: StepResult) -> DriveStep:
        """Record the cycle's result; start the next module when this one is over."""
        if self._current is None:
            raise RunOver("the sequence is over")
        drive = self._current.apply(control, result)
        self._advance()
        return drive

    def step(self) -> DriveStep:
        """One whole cycle on the runner's own simulator."""
        control = self.decide()
        return self.apply(control, self.sim.step(control.command))

    def _advance(self) -> None:
        # Start modules (a zero budget ends one at once) until one needs a cycle.
        while True:
            current = self._current
            if current is not None:
                if current.result is None:
                    return
                run = current.result
                self._runs.append(run)
                self._left -= run.steps
                self._current = None
                if not run.succeeded:
                    self._outcome = run.outcome
                    break
            if len(self._runs) == len(self.calls):
                break
            module, params = self.calls[len(self._runs)]
            self._current = ModuleRunner(
                self.sim, module, params, budget=self._left, **self._kwargs, **self._options
            )
        self.result = SequenceRun(
            runs=tuple(self._runs), outcome=self._outcome, calls=len(self.calls)
        )


def run_sequence(
    sim: LocalBody,
    calls: Sequence[SequenceItem],
    *,
    budget: int,
    stop_on_stuck: bool = True,
    record: bool = True,
    **options: Any,
) -> SequenceRun:
    """Run ``calls`` one after the other on ``sim`` within ``budget`` steps in all.

    Each module starts afresh (a new controller) when the one before succeeded; the
    sequence ends at the first module that does not succeed.  ``options`` go to every
    module's controller (see :class:`ModuleSession`).
    """
    runner = SequenceRunner(
        sim, calls, budget=budget, stop_on_stuck=stop_on_stuck, record=record, **options
    )
    while runner.result is None:
        runner.step()
    return runner.result


def library_calls(command: str, *, from_room: str | None, to_room: str) -> list[SequenceItem]:
    """The default library's ``command`` for one task, as the modules run it in order.

    Expanded exactly as the planner expands a fresh service's library (the placeholders
    filled from ``from_room`` and ``to_room``), its subtasks joined into one sequence.
    """
    subtasks = parse_definition(DEFAULT_LIBRARY[command], rooms=())
    plan = expand(command, 1, subtasks, from_room=from_room, to_room=to_room)
    return [(call.module, dict(call.params)) for s in plan.subtasks for call in s.modules]


def delivery_calls(from_room: str, to_room: str) -> list[SequenceItem]:
    """The default library's *deliver* sequence: fetch from ``from_room``, bring to ``to_room``."""
    return library_calls("deliver", from_room=from_room, to_room=to_room)


def go_calls(to_room: str) -> list[SequenceItem]:
    """The default library's *go* sequence: to the corridor, then into ``to_room``."""
    return library_calls("go", from_room=None, to_room=to_room)


@dataclass(frozen=True, slots=True)
class DeliveryOutcome:
    """The result of :func:`deliver`, judged by ground truth.

    ``parcel`` is the id of the parcel the user put down in ``from_room``; ``gripped``
    the id of the object find_object picked up (``None`` if it never did);
    ``delivered`` is true when the gripped object lies, released, inside ``to_room``.
    """

    from_room: str
    to_room: str
    parcel: str
    gripped: str | None
    delivered: bool
    run: SequenceRun

    @property
    def steps(self) -> int:
        """Control cycles used by the delivery's module sequence."""
        return self.run.steps


def deliver(
    sim: LocalBody,
    from_room: str,
    to_room: str,
    *,
    budget: int,
    record: bool = True,
    **options: Any,
) -> DeliveryOutcome:
    """One delivery as a user would see it: put a parcel in ``from_room``, run *deliver*.

    The parcel is placed with :meth:`Simulator.place_parcel` (a no-op when one already
    lies at the spot); the sequence is :func:`delivery_calls` within ``budget`` steps.
    The delivered parcel stays where the robot put it down (the recipient takes it
    away with :meth:`Simulator.collect`).
    """
    parcel = sim.place_parcel(from_room)
    run = run_sequence(
        sim, delivery_calls(from_room, to_room), budget=budget, record=record, **options
    )
    return _judge(sim, from_room, to_room, parcel, run)


def _judge(
    sim: LocalBody, from_room: str, to_room: str, parcel: str, run: SequenceRun
) -> DeliveryOutcome:
    """A finished *deliver* run as the user sees it (ground truth: where the parcel lies)."""
    fetched = [r for r in run.runs if r.module == ModuleName.FIND_OBJECT and r.succeeded]
    gripped = fetched[0].held if fetched else None
    delivered = False
    if run.succeeded and gripped is not None and sim.held_object() is None:
        where = {o.name: o.region for o in sim.ground_truth().objects}
        delivered = where.get(gripped) == to_room
    return DeliveryOutcome(from_room, to_room, parcel, gripped, delivered, run)


@dataclass(frozen=True, slots=True)
class FleetRun:
    """The result of :func:`run_fleet`: each robot's sequence run, and the ticks used.

    ``ticks`` is the number of fleet steps until the last robot finished (or the budget
    ran out); each robot's own ``runs[id].steps`` counts the cycles it drove.
    """

    runs: Mapping[str, SequenceRun]
    ticks: int

    @property
    def succeeded(self) -> bool:
        """Whether every robot's sequence succeeded."""
        return all(run.succeeded for run in self.runs.values())


def run_fleet(
    fleet: Fleet,
    plans: Mapping[str, Sequence[SequenceItem]],
    *,
    budget: int,
    stop_on_stuck: bool = True,
    record: bool = True,
    **options: Any,
) -> FleetRun:
    """Run a module sequence on each of several robots of ``fleet``, all at once.

    ``plans`` maps robot ids to their sequences; each robot has ``budget`` steps for
    its own sequence.  Every tick, each robot still working decides on its latest
    percept, then the fleet runs one tick with all the commands (robots that are done,
    and robots without a plan, hold still).  Deterministic: robots act in fleet order.
    """
    runners = {
        robot_id: SequenceRunner(
            fleet.robot(robot_id),
            calls,
            budget=budget,
            stop_on_stuck=stop_on_stuck,
            record=record,
            **options,
        )
        for robot_id, calls in plans.items()
    }
    order = [robot_id for robot_id in fleet.robot_ids if robot_id in runners]
    ticks = 0
    while True:
        active = [robot_id for robot_id in order if not runners[robot_id].done]
        if not active:
            break
        controls = {robot_id: runners[robot_id].decide() for robot_id in active}
        results = fleet.step({robot_id: c.command for robot_id, c in controls.items()})
        ticks += 1
        for robot_id in active:
            runners[robot_id].apply(controls[robot_id], results[robot_id])
    runs: dict[str, SequenceRun] = {}
    for robot_id in order:
        result = runners[robot_id].result
        assert result is not None
        runs[robot_id] = result
    return FleetRun(runs=runs, ticks=ticks)


def deliver_fleet(
    fleet: Fleet,
    tasks: Mapping[str, tuple[str, str]],
    *,
    budget: int,
    record: bool = True,
    **options: Any,
) -> dict[str, DeliveryOutcome]:
    """Several deliveries at once, one per robot: ``tasks`` maps a robot id to
    ``(from_room, to_room)``.

    Each parcel is placed as in :func:`deliver`, then every robot runs its *deliver*
    sequence (:func:`run_fleet`, ``budget`` steps each); each delivery is judged by
    ground truth as in :func:`deliver`.
    """
    parcels = {robot_id: fleet.place_parcel(src) for robot_id, (src, _) in tasks.items()}
    plan = {robot_id: delivery_calls(src, dst) for robot_id, (src, dst) in tasks.items()}
    result = run_fleet(fleet, plan, budget=budget, record=record, **options)
    return {
        robot_id: _judge(fleet.robot(robot_id), src, dst, parcels[robot_id], result.runs[robot_id])
        for robot_id, (src, dst) in tasks.items()
    }


def random_start(world: World, rng: np.random.Generator, *, clearance: float = 15.0) -> Pose:
    """A random free pose anywhere in the office: for random-start experiments.

    Uniform over the floor of every region (rooms and corridor), with a uniform
    heading in [-π, π); the robot's rim stays ``clearance`` mm (≥ 0) from walls and
    doors and clear of the object spots.  Deterministic for a given ``rng`` state.
    """
    radius = KHEPERA_II.radius
    rects = [r.rect for r in world.regions]
    areas = np.asarray([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in rects], dtype=np.float64)
    segments = [(w.a, w.b) for w in world.walls] + [(d.a, d.b) for d in world.doors]
    while True:
        x0, y0, x1, y1 = rects[int(rng.choice(len(rects), p=areas / areas.sum()))]
        x = float(rng.uniform(x0, x1))
        y = float(rng.uniform(y0, y1))
        heading = float(rng.uniform(-math.pi, math.pi))
        near_wall = any(
            point_segment_distance((x, y), a, b) < radius + clearance for a, b in segments
        )
        near_object = any(
            math.dist((x, y), spot.at) < radius + spot.radius + clearance for spot in world.objects
        )
        if not near_wall and not near_object:
            return Pose(x, y, heading)


def random_task(world: World, seed: int) -> tuple[Pose, str, str]:
    """The random-start delivery number ``seed``: a free start pose and a room pair.

    Deterministic in ``seed`` (its own generator, independent of the simulator's
    noise); the pair is two different rooms, the start anywhere free
    (:func:`random_start`).  Run it with ``Simulator(world, seed, start=pose)``, so the
    robot starts not knowing where it is.
    """
    rng = np.random.default_rng([seed, 2024])
    pose = random_start(world, rng)
    from_room, to_room = (str(r) for r in rng.choice(list(world.rooms), 2, replace=False))
    return pose, from_room, to_room
