"""The limit of sequence adjustment: the best order of a task set, by exhaustive search.

Travel costs are measured in the same simulator, with the same modules the planner's
*deliver* sequence runs (:mod:`app.robot.driver`), by branching one simulation with
snapshots so every measurement starts from a realistic state:

* ``empty[(p, f)]`` — *navigate, go_to_room(f)*: the empty trip from ``p`` to room ``f``;
  ``p`` is the corridor start or "just released a parcel in room p" (every release
  spot measured in ``p``, the fewest steps counting);
* ``loaded[(f, t)]`` — *find_object, navigate, go_to_room(t), release_object* started
  on entering ``f`` from the corridor (the robot came from elsewhere);
* ``chained[(f, t)]`` — the same, started where the robot has just released a parcel
  in ``f`` (the natural-next case: no empty trip; again the fewest steps over the
  release spots measured in ``f``).

An order's cost from the corridor is Σ ``empty[(place, f)] + loaded[(f, t)]``, or
``chained[(f, t)]`` when the robot already is in ``f``; :func:`best_order` tries every
order (7! = 5040 for seven tasks).

Each leg is a noisy simulation, and a real run is a sum of such samples, so one run per
leg is not a bound (a real run beat it).  Every leg is therefore measured several times
and the fewest steps count: the corridor and loaded legs once from each of
:data:`NOISE_SEEDS` differently seeded simulations; the legs from a room from
:data:`NOISE_SEEDS` release spots in that room, each left by a different seed's run (so
by a different noise stream).  An experiment reports ``limit_beaten`` when a real run
still needs fewer steps than the limit (:func:`limit_beaten`).  The legs depend only on
the world and the seed, not on the tasks: :func:`cached_travel` measures them once per
seed in a process.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.core.modules import CORRIDOR, ModuleName
from app.experiments.runner import TaskSpec
from app.robot.driver import SequenceItem, go_calls, run_sequence
from app.robot.sim import Simulator
from app.robot.world import World

BUDGET = 1500
"""Steps allowed per measured leg (the delivery budget of docs/BEHAVIOUR.md)."""


def carry_calls(to_room: str) -> list[SequenceItem]:
    """A loaded or chained leg: pick up here, then deliver to ``to_room``."""
    return [
        (ModuleName.FIND_OBJECT, {}),
        (ModuleName.NAVIGATE, {}),
        (ModuleName.GO_TO_ROOM, {"room": to_room}),
        (ModuleName.RELEASE_OBJECT, {}),
    ]


@dataclass(frozen=True, slots=True)
class TravelTable:
    """Measured steps of the legs a delivery order is made of (module docstring)."""

    empty: Mapping[tuple[str, str], int]
    loaded: Mapping[tuple[str, str], int]
    chained: Mapping[tuple[str, str], int]
    failed: tuple[str, ...] = ()
    """Legs no run of which reached its goal within the budget (their cost is the budget)."""
    noise_seeds: tuple[int, ...] = ()
    """The simulator seeds the legs were measured with (the fewest steps count)."""

    def to_json(self) -> dict[str, Any]:
        def table(m: Mapping[tuple[str, str], int]) -> dict[str, int]:
            return {f"{a}->{b}": v for (a, b), v in sorted(m.items())}

        return {
            "empty": table(self.empty),
            "loaded": table(self.loaded),
            "chained": table(self.chained),
            "failed": list(self.failed),
            "noise_seeds": list(self.noise_seeds),
        }


NOISE_SEEDS = 3
"""How many noise samples each leg gets; the fewest steps count."""


def noise_seeds(seed: int, count: int = NOISE_SEEDS) -> tuple[int, ...]:
    """The simulator seeds a limit for ``seed`` is measured with (``seed`` first)."""
    return tuple(seed + 7919 * k for k in range(count))


def measure_travel(world: World, seed: int = 1, *, samples: int = NOISE_SEEDS) -> TravelTable:
    """Measure every leg ``samples`` times, branching from snapshots of seeded simulations."""
    if samples < 1:
        raise ValueError("samples must be at least 1")
    rooms = list(world.rooms)
    runs: dict[str, list[int | None]] = {}

    def run(
        snapshot: dict[str, Any],
        calls: list[SequenceItem],
        parcel_in: str | None,
        budget: int = BUDGET,
    ) -> tuple[int | None, dict[str, Any]]:
        """Steps of one run of ``calls`` (None: not done within ``budget``) and its end state."""
        sim = Simulator.restore(world, snapshot)
        parcel = sim.place_parcel(parcel_in) if parcel_in else None
        sequence = run_sequence(sim, calls, budget=budget, record=False)
        if parcel is not None and sim.held_object() is None and parcel in sim.object_ids():
            sim.collect(parcel)  # the recipient takes it away, as in the service
        return (sequence.steps if sequence.succeeded else None), sim.snapshot()

    def best(name: str) -> int:
        """The fewest steps so far of leg ``name`` (the budget when no run was done)."""
        return min((s for s in runs.get(name, []) if s is not None), default=BUDGET)

    def sample(
        name: str, snapshot: dict[str, Any], calls: list[SequenceItem], parcel_in: str | None
    ) -> dict[str, Any] | None:
        """One more run of leg ``name``: its end state when it was done within the budget.

        A run cannot lower the least once it has taken as many steps, so later samples
        of a leg get the best so far as their budget.
        """
        steps, after = run(snapshot, calls, parcel_in, best(name))
        runs.setdefault(name, []).append(steps)
        return after if steps is not None else None

    released: dict[str, list[list[dict[str, Any]]]] = {t: [] for t in rooms}
    for noise in noise_seeds(seed, samples):
        start = Simulator(world, noise, start=CORRIDOR).snapshot()
        spots: dict[str, list[dict[str, Any]]] = {t: [] for t in rooms}
        for f in rooms:
            steps, entered = run(start, go_calls(f), None)
            runs.setdefault(f"corridor->{f}", []).append(steps)
            if steps is None:
                continue
            for t in rooms:
                if t != f:
                    # the full budget: a slower run still leaves a release spot
                    steps, after = run(entered, carry_calls(t), f)
                    runs.setdefault(f"{f}=>{t}", []).append(steps)
                    if steps is not None:
                        spots[t].append(after)
        for t in rooms:
            released[t].append(spots[t])
    # A leg from a room starts wherever the last parcel was left there.  Each sample
    # starts from a release spot of another seed's run, and of another incoming leg.
    for p in rooms:
        chosen = [spots[k % len(spots)] for k, spots in enumerate(released[p]) if spots]
        for f in rooms:
            if f == p:
                continue
            for spot in chosen:
                sample(f"{p}->{f}", spot, go_calls(f), None)
                sample(f"{p}=>{f} (chained)", spot, carry_calls(f), p)
    empty = {(CORRIDOR, f): best(f"corridor->{f}") for f in rooms}
    loaded: dict[tuple[str, str], int] = {}
    chained: dict[tuple[str, str], int] = {}
    legs = [f"corridor->{f}" for f in rooms]
    for p in rooms:
        for f in rooms:
            if f != p:
                empty[(p, f)] = best(f"{p}->{f}")
                loaded[(p, f)] = best(f"{p}=>{f}")
                chained[(p, f)] = best(f"{p}=>{f} (chained)")
                legs += [f"{p}->{f}", f"{p}=>{f}", f"{p}=>{f} (chained)"]
    # legs no run of which was done within the budget (their cost is the budget)
    failed = tuple(n for n in legs if all(s is None for s in runs.get(n, [None])))
    return TravelTable(empty, loaded, chained, failed, noise_seeds(seed, samples))


_TRAVEL: dict[tuple[int, int, int], tuple[World, TravelTable]] = {}


def cached_travel(world: World, seed: int, *, samples: int = NOISE_SEEDS) -> TravelTable:
    """:func:`measure_travel`, measured once per world and seed in this process."""
    key = (id(world), seed, samples)
    hit = _TRAVEL.get(key)
    if hit is None or hit[0] is not world:
        # the world is kept with its table, so its id cannot be reused by another
        hit = (world, measure_travel(world, seed, samples=samples))
        _TRAVEL[key] = hit
    return hit[1]


@dataclass(frozen=True, slots=True)
class OrderCost:
    """An order of the tasks (by ``TaskSpec.order``), its steps and its finish steps."""

    order: tuple[int, ...]
    steps: int
    finish: tuple[int, ...]
    deadlines_met: int

    def to_json(self) -> dict[str, Any]:
        return {
            "order": list(self.order),
            "steps": self.steps,
            "finish_steps": list(self.finish),
            "deadlines_met": self.deadlines_met,
        }


def order_cost(tasks: Sequence[TaskSpec], table: TravelTable, start: str = CORRIDOR) -> OrderCost:
    """Steps to do ``tasks`` in the given order from ``start`` (a room or the corridor)."""
    place = start
    total = 0
    finish = []
    met = 0
    for task in tasks:
        if place == task.from_room:
            total += table.chained[(task.from_room, task.to_room)]
        else:
            total += table.empty[(place, task.from_room)]
            total += table.loaded[(task.from_room, task.to_room)]
        finish.append(total)
        met += total <= task.deadline_steps
        place = task.to_room
    return OrderCost(tuple(t.order for t in tasks), total, tuple(finish), met)


def best_order(
    tasks: Sequence[TaskSpec], table: TravelTable, start: str = CORRIDOR
) -> tuple[OrderCost, OrderCost | None, int]:
    """(the cheapest order, the cheapest meeting every deadline or None, orders tried)."""
    best: OrderCost | None = None
    best_on_time: OrderCost | None = None
    tried = 0
    for perm in itertools.permutations(tasks):
        tried += 1
        cost = order_cost(perm, table, start)
        if best is None or cost.steps < best.steps:
            best = cost
        if cost.deadlines_met == len(tasks) and (
            best_on_time is None or cost.steps < best_on_time.steps
        ):
            best_on_time = cost
    assert best is not None
    return best, best_on_time, tried


def limit_beaten(
    best: OrderCost, best_on_time: OrderCost | None, runs: Sequence[tuple[int, bool]]
) -> bool:
    """Whether a real run ``(total steps, met every deadline)`` beat the limit.

    No order is cheaper than ``best``, and no order meeting every deadline is cheaper
    than ``best_on_time``: a run below either (the second only if it met every deadline
    too) shows that the measured legs are not a bound.
    """
    for steps, on_time in runs:
        if steps < best.steps:
            return True
        if on_time and best_on_time is not None and steps < best_on_time.steps:
            return True
    return False
