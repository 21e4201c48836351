"""The step-level glue between a behaviour controller and the simulator.

One :meth:`ModuleSession.step` is one control cycle: the percept the simulator's last
step produced goes into the controller, the controller's command goes into
:meth:`Simulator.step`.  Nothing here blocks, sleeps or reads a clock; pacing belongs
to the caller (the robot worker, the experiments).

Three levels, each built on the one before:

* :class:`ModuleSession` — one module (with its common helpers) on one simulator, one
  step at a time; the worker uses it so it can interleave check events, telemetry and
  feedback between steps;
* :func:`run_module` — a session run until its module SUCCEEDS, reports STUCK, or the
  step budget is spent;
* :func:`run_sequence` — a module sequence such as the default library's *deliver*
  (:func:`delivery_calls`) or *go* (:func:`go_calls`), one module after the other
  within one shared budget.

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
from app.robot.khepera import KHEPERA_II
from app.robot.sim import Pose, Simulator, StepResult
from app.robot.world import World

TimelineRow = tuple[int, str, str | None, str | None, str | None]
"""One step of a timeline: ``(step, module, behaviour, believed room, true region)``.

``step`` is the simulator's step count after the cycle; ``module`` / ``behaviour`` are
who acted (``behaviour`` is ``None`` on the stop that reports success); the believed
room is the room tracker's, the true region is ground truth (``None`` in a doorway).
"""

ModuleCall = tuple[str, Mapping[str, str]]
"""A module name and its parameters, as the behaviour library lists them."""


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
    """One module (with its common helpers) driving one simulator, step by step.

    ``module`` and ``params`` are what the planner's sequence lists (for example
    ``"go_to_room", {"room": "room1"}``); ``options`` go to
    :func:`~app.behaviour.create_controller` as well (``config=``, ``engine_config=``).
    Unknown modules or wrong parameters raise as the registry does.  The controller
    is reset on construction.  With ``record`` each step appends a
    :data:`TimelineRow` to :attr:`timeline`.

    The session owns no simulator state: several sessions may drive the same
    simulator one after another (a sequence), and the simulator may be changed
    between steps (doors, parcels).
    """

    def __init__(
        self,
        sim: Simulator,
        module: str,
        params: Mapping[str, str] | None = None,
        *,
        record: bool = True,
        **options: Any,
    ) -> None:
        self.sim = sim
        self.module = module
        self.params: dict[str, str] = dict(params or {})
        kwargs: dict[str, Any] = {**self.params, **options}
        self.controller: ModuleController = create_controller(module, **kwargs)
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

        The controller sees the percept the simulator's previous step produced (not a
        fresh reading: a percept is computed once per step).
        """
        sim = self.sim
        control = self.controller.step(sim.percept())
        result = sim.step(control.command)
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


def run_module(
    sim: Simulator,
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
    if budget < 0:
        raise ValueError(f"budget must be >= 0, got {budget}")
    session = ModuleSession(sim, module, params, record=record, **options)
    outcome = RunOutcome.EXHAUSTED
    blocked = 0
    while session.steps < budget:
        status = session.step().status
        if status is ModuleStatus.SUCCEEDED:
            outcome = RunOutcome.SUCCEEDED
            break
        if status is ModuleStatus.BLOCKED:
            blocked += 1
        elif status is ModuleStatus.STUCK and stop_on_stuck:
            outcome = RunOutcome.STUCK
            break
    return ModuleRun(
        module=module,
        params=dict(session.params),
        steps=session.steps,
        outcome=outcome,
        status=session.status,
        blocked_steps=blocked,
        held=sim.held_object(),
        timeline=tuple(session.timeline),
    )


def run_sequence(
    sim: Simulator,
    calls: Sequence[ModuleCall],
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
    if budget < 0:
        raise ValueError(f"budget must be >= 0, got {budget}")
    runs: list[ModuleRun] = []
    left = budget
    outcome = RunOutcome.SUCCEEDED
    for module, params in calls:
        run = run_module(
            sim,
            module,
            params,
            budget=left,
            stop_on_stuck=stop_on_stuck,
            record=record,
            **options,
        )
        runs.append(run)
        left -= run.steps
        if not run.succeeded:
            outcome = run.outcome
            break
    return SequenceRun(runs=tuple(runs), outcome=outcome, calls=len(calls))


def delivery_calls(from_room: str, to_room: str) -> list[ModuleCall]:
    """The default library's *deliver* sequence: fetch from ``from_room``, bring to ``to_room``."""
    return [
        ("navigate", {}),
        ("go_to_room", {"room": from_room}),
        ("find_object", {}),
        ("navigate", {}),
        ("go_to_room", {"room": to_room}),
        ("release_object", {}),
    ]


def go_calls(to_room: str) -> list[ModuleCall]:
    """The default library's *go* sequence: to the corridor, then into ``to_room``."""
    return [("navigate", {}), ("go_to_room", {"room": to_room})]


@dataclass(frozen=True, slots=True)
class Delivery:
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
    sim: Simulator,
    from_room: str,
    to_room: str,
    *,
    budget: int,
    record: bool = True,
    **options: Any,
) -> Delivery:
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
    fetched = [r for r in run.runs if r.module == "find_object" and r.succeeded]
    gripped = fetched[0].held if fetched else None
    delivered = False
    if run.succeeded and gripped is not None and sim.held_object() is None:
        where = {o.name: o.region for o in sim.ground_truth().objects}
        delivered = where.get(gripped) == to_room
    return Delivery(from_room, to_room, parcel, gripped, delivered, run)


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
        near_wall = any(_segment_distance((x, y), a, b) < radius + clearance for a, b in segments)
        near_object = any(
            math.dist((x, y), spot.at) < radius + spot.radius + clearance for spot in world.objects
        )
        if not near_wall and not near_object:
            return Pose(x, y, heading)


def _segment_distance(
    p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]
) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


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
