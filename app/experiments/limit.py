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
order (7! = 5040 for seven tasks).  Each cost is a noisy simulation, so a real run can
still beat the "limit" by a few steps.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.experiments.runner import TaskSpec
from app.robot.driver import SequenceItem, go_calls, run_sequence
from app.robot.sim import Simulator
from app.robot.world import World

CORRIDOR = "corridor"
BUDGET = 1500
"""Steps allowed per measured leg (the delivery budget of docs/BEHAVIOUR.md)."""


def _carry_calls(to_room: str) -> list[SequenceItem]:
    return [
        ("find_object", {}),
        ("navigate", {}),
        ("go_to_room", {"room": to_room}),
        ("release_object", {}),
    ]


@dataclass(frozen=True, slots=True)
class TravelTable:
    """Measured steps of the legs a delivery order is made of (module docstring)."""

    empty: Mapping[tuple[str, str], int]
    loaded: Mapping[tuple[str, str], int]
    chained: Mapping[tuple[str, str], int]
    failed: tuple[str, ...] = ()
    """Legs no run of which reached its goal within the budget (their cost is the budget)."""

    def to_json(self) -> dict[str, Any]:
        def table(m: Mapping[tuple[str, str], int]) -> dict[str, int]:
            return {f"{a}->{b}": v for (a, b), v in sorted(m.items())}

        return {
            "empty": table(self.empty),
            "loaded": table(self.loaded),
            "chained": table(self.chained),
            "failed": list(self.failed),
        }


def measure_travel(world: World, seed: int = 1) -> TravelTable:
    """Measure every leg, branching from snapshots of one seeded simulation."""
    rooms = list(world.rooms)
    empty: dict[tuple[str, str], int] = {}
    loaded: dict[tuple[str, str], int] = {}
    chained: dict[tuple[str, str], int] = {}
    failed: list[str] = []
    start = Simulator(world, seed, start=CORRIDOR).snapshot()

    def run(
        snapshot: dict[str, Any], calls: list[SequenceItem], parcel_in: str | None
    ) -> tuple[int | None, dict[str, Any]]:
        """Steps of one run of ``calls`` (None: it failed) and the state it ended in."""
        sim = Simulator.restore(world, snapshot)
        parcel = sim.place_parcel(parcel_in) if parcel_in else None
        sequence = run_sequence(sim, calls, budget=BUDGET, record=False)
        if parcel is not None and sim.held_object() is None and parcel in sim.object_ids():
            sim.collect(parcel)  # the recipient takes it away, as in the service
        return (sequence.steps if sequence.succeeded else None), sim.snapshot()

    def cost(name: str, steps: list[int | None]) -> int:
        """The fewest steps of the runs that succeeded; the budget if none did."""
        done = [s for s in steps if s is not None]
        if not done:
            failed.append(name)
        return min(done, default=BUDGET)

    entered: dict[str, dict[str, Any]] = {}
    for f in rooms:
        steps, entered[f] = run(start, go_calls(f), None)
        empty[(CORRIDOR, f)] = cost(f"corridor->{f}", [steps])
    released: dict[str, list[dict[str, Any]]] = {t: [] for t in rooms}
    for f in rooms:
        for t in rooms:
            if t != f:
                steps, after = run(entered[f], _carry_calls(t), f)
                loaded[(f, t)] = cost(f"{f}=>{t}", [steps])
                if steps is not None:
                    released[t].append(after)
    # A leg from a room starts wherever the last parcel was left there: every release
    # spot measured in that room is tried and the fewest steps count (a limit is a bound).
    for p in rooms:
        for f in rooms:
            if f != p:
                spots = released[p]
                empty[(p, f)] = cost(
                    f"{p}->{f}", [run(spot, go_calls(f), None)[0] for spot in spots]
                )
                chained[(p, f)] = cost(
                    f"{p}=>{f} (chained)", [run(spot, _carry_calls(f), p)[0] for spot in spots]
                )
    return TravelTable(empty, loaded, chained, tuple(failed))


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
