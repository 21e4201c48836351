"""The sequence optimiser: the order of the open work that its own estimates say is best.

Input: the open tasks the robot may do (their remaining subtasks from their checkpoint,
deadline, feedback, whether the robot already works on one or carries its parcel, and
their place in the Eq (3)-(4) order), the robot's room and the travel-cost estimates.
Output: a :class:`SequencePlan` — the order, with the estimated start, pick-up and
finish of every task in steps from now, and the reason the order was chosen, as a value.

A task is done to its end once begun (one gripper: a pick-up is followed by its own
drop-off).  The order must put, in this order (hard rules, the paper's semantics):

1. tasks whose parcel the robot carries (nothing else fits the gripper);
2. Critical tasks; 3. normal tasks; 4. Minor tasks (Minor sinks).

Held tasks (Wait) are not scheduled until released.  Among the orders that keep these
rules the objective is lexicographic: most tasks meeting their deadlines, then least
total lateness, then fewest estimated steps; the Eq (3)-(4) order breaks ties (the order
whose ranks read first in dictionary order).

Up to :data:`EXACT_LIMIT` tasks the order is exact (depth-first branch and bound over
the orders, children in Eq (3)-(4) order, with a lower bound and dominance on
(tasks done, place)); beyond, the top :data:`HORIZON` tasks by Eq (3)-(4) are ordered by
cheapest insertion and local search within :data:`MOVE_BUDGET` evaluated moves (the
pure core reads no clock, so its time budget is counted in moves), the rest follow in
Eq (3)-(4) order without estimates.  The horizon's order is never worse by the
estimates than its Eq (3)-(4) order: that order is the search's starting point.

Pure: no I/O, no clock.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np
import numpy.typing as npt

from app.core.modules import ModuleName
from app.scheduler.estimates import CORRIDOR, LegKind, TravelCosts, place_after
from app.scheduler.model import GRIP_DELTA, ModuleCall, Plan, load_after, skip_count

# Plain strings for the hot loops (an enum member's attribute look-up costs more than the
# comparison it feeds).
_NAVIGATE = ModuleName.NAVIGATE.value
_GO_TO_ROOM = ModuleName.GO_TO_ROOM.value
_FIND_OBJECT = ModuleName.FIND_OBJECT.value

EXACT_LIMIT = 10
"""Up to this many tasks the order is exact."""

HORIZON = 10
"""Beyond :data:`EXACT_LIMIT`, how many of the top tasks by Eq (3)-(4) are ordered."""

MOVE_BUDGET = 1500
"""Beyond :data:`EXACT_LIMIT`, at most this many orders are evaluated by local search."""

_EPSILON = 1e-6
"""Slack for float sums computed in another order (the steps-to-go table)."""


def _better(
    key: tuple[int, float, float],
    ranks: list[int],
    best_key: tuple[int, float, float],
    best_ranks: list[int],
) -> bool:
    """Whether an order valued ``key`` beats the best so far: fewer deadlines missed, then
    less lateness, then fewer steps, where sums within :data:`_EPSILON` are equal (the same
    legs added in another order differ only by float rounding), then Eq (3)-(4)'s ranks."""
    if key[0] != best_key[0]:
        return key[0] < best_key[0]
    for part in (1, 2):
        if abs(key[part] - best_key[part]) > _EPSILON:
            return key[part] < best_key[part]
    return ranks < best_ranks


NODE_BUDGET = 200_000
"""The exact search gives up (keeping the best order found) after this many nodes."""


class SequenceReason(StrEnum):
    """How the order was found."""

    NOTHING = "nothing"
    """No task to schedule."""
    EXACT = "exact"
    """The best order by the objective (all orders considered)."""
    HORIZON = "horizon"
    """Too many tasks for the exact search: the top ones ordered by local search."""
    BUDGET = "budget"
    """The exact search ran out of its node budget: the best order found so far."""
    GIVEN = "given"
    """An order the caller gave (e.g. going on with the robot's own plan), estimated."""


@dataclass(frozen=True, slots=True)
class OpenTask:
    """A task the optimiser may schedule.

    ``deadline_steps`` is its deadline in steps from now (negative: overdue); ``rank``
    its 0-based place in the Eq (3)-(4) order; ``current`` marks the task the robot
    works on now (its progress in the current subtask counts only if it goes first:
    a task left for another resumes from its checkpoint); ``carried`` that its parcel is
    in the robot's gripper (derived from the plan position when not given);
    ``from_room`` its pick-up room and ``submitted`` its place in submission order (what
    :func:`greedy_order` replays Eq (3)-(4) with).
    """

    id: int
    plan: Plan
    checkpoint: int
    deadline_steps: float
    rank: int
    module_index: int = 0
    critical: bool = False
    minor: bool = False
    held: bool = False
    current: bool = False
    from_room: str | None = None
    submitted: int = 0

    @property
    def carried(self) -> bool:
        """True when the robot holds this task's parcel (it must be finished first)."""
        module_index = self.module_index if self.current else 0
        return load_after(self.plan, self.checkpoint, module_index) > 0

    @property
    def tier(self) -> int:
        """0 carried, 1 Critical, 2 normal, 3 Minor: the order keeps tiers ascending."""
        if self.carried:
            return 0
        if self.critical:
            return 1
        return 3 if self.minor else 2


@dataclass(frozen=True, slots=True)
class PlannedTask:
    """One task of a plan, in steps from now (None: not estimated, beyond the horizon)."""

    id: int
    start_steps: float | None
    pickup_steps: float | None
    """When its parcel is picked up (None: already aboard, or no pick-up ahead)."""
    finish_steps: float | None
    late: bool | None


@dataclass(frozen=True, slots=True)
class Objective:
    """The lexicographic value of an order (smaller is better)."""

    missed: int
    lateness_steps: float
    total_steps: float

    def key(self) -> tuple[int, float, float]:
        """The comparison key."""
        return (self.missed, self.lateness_steps, self.total_steps)

    def to_json(self) -> dict[str, Any]:
        """For events."""
        return {
            "missed": self.missed,
            "lateness_steps": round(self.lateness_steps, 1),
            "total_steps": round(self.total_steps, 1),
        }


@dataclass(frozen=True, slots=True)
class SequencePlan:
    """The optimiser's answer: the order, its estimates, its value and why."""

    tasks: tuple[PlannedTask, ...]
    objective: Objective
    reason: SequenceReason
    nodes: int = 0

    @property
    def order(self) -> tuple[int, ...]:
        """Task ids in the planned order."""
        return tuple(t.id for t in self.tasks)

    def to_json(self) -> dict[str, Any]:
        """For the events that record a decision."""
        return {
            "order": list(self.order),
            "reason": self.reason.value,
            **self.objective.to_json(),
        }


# ---------------------------------------------------------------------------------------
# Estimating one task from a place


@dataclass(frozen=True, slots=True)
class Leg:
    """A task done from a place: its steps, when its pick-up is done, where it ends (and
    the way it came into that room: the room its last leg left, when known)."""

    steps: float
    pickup: float | None
    end: str | None
    way_in: str | None = None


def estimate_task(
    task: OpenTask,
    origin: str | None,
    costs: TravelCosts,
    *,
    keep_progress: bool,
    way_in: str | None = None,
) -> Leg:
    """The task's remaining work started at ``origin`` (modules the robot skips skipped).

    A ``navigate`` followed by a ``go_to_room`` is one leg, estimated by where it starts,
    whether a parcel is aboard and the way the robot came into the room it leaves
    (:meth:`TravelCosts.leg`); a ``find_object`` by whether the robot came into the room
    for it or already was there (chained), and by its way in.  ``way_in`` is the way the
    robot came into ``origin`` (None: unknown).
    """
    plan = task.plan
    place = origin
    came_in = way_in
    total = 0.0
    pickup: float | None = None
    load = load_after(plan, task.checkpoint, task.module_index if keep_progress else 0)
    for s_index in range(task.checkpoint + 1, len(plan.subtasks)):
        modules = plan.subtasks[s_index].modules
        first = s_index == task.checkpoint + 1
        start = task.module_index if keep_progress and first else 0
        skipped = False
        if start == 0:
            start = skip_count(plan.subtasks[s_index], place)
            skipped = start > 0
        ran_leg = False
        i = start
        while i < len(modules):
            call = modules[i]
            in_progress = keep_progress and first and i == task.module_index and i > 0
            follows = modules[i + 1] if i + 1 < len(modules) else None
            if (
                call.module == _NAVIGATE
                and follows is not None
                and follows.module == _GO_TO_ROOM
                and place is not None
                and place != CORRIDOR  # where in the corridor is not known
                and not in_progress
            ):
                kind = LegKind.LOADED if load > 0 else LegKind.EMPTY
                room = follows.params["room"]
                total += costs.leg(kind, place, room, came_in)
                came_in = place
                place = room
                ran_leg = True
                i += 2
                continue
            if in_progress and _arrived(call, place):
                pass  # the robot is already where this module leads
            elif call.module == _FIND_OBJECT and place is not None:
                total += costs.find(
                    place, chained=skipped or not (ran_leg or i > 0), way_in=came_in
                )
            else:
                total += costs.estimate(call, place)
            if call.module == _GO_TO_ROOM and call.params.get("room") != place:
                came_in = place if place == CORRIDOR else None
            elif call.module == _NAVIGATE:
                came_in = None
            place = place_after(call, place)
            load += GRIP_DELTA.get(call.module, 0)
            if pickup is None and call.module == _FIND_OBJECT:
                pickup = total
            i += 1
    return Leg(total, pickup, place, came_in)


def _arrived(call: ModuleCall, place: str | None) -> bool:
    """True when the robot already is where the module it is running leads (it has
    recognised the room a ``go_to_room`` goes to, or left the room it ``navigate``s out
    of): what is left of that module costs next to nothing."""
    if call.module == _GO_TO_ROOM:
        return call.params.get("room") == place
    return call.module == _NAVIGATE and place == CORRIDOR


_Place = tuple[str | None, str | None]
"""Where a task can start: a room, and the way the robot came into it (None: unknown)."""


class _Table:
    """Every task's leg from every place it can start at, by index (the search's data)."""

    def __init__(
        self,
        tasks: Sequence[OpenTask],
        robot_room: str | None,
        costs: TravelCosts,
        way_in: str | None = None,
    ) -> None:
        self.tasks = list(tasks)
        n = len(self.tasks)
        self.first: list[Leg | None] = [
            estimate_task(t, robot_room, costs, keep_progress=True, way_in=way_in)
            if t.current and t.module_index > 0
            else None
            for t in self.tasks
        ]
        # Every place a task can start at: the robot's room (with the way it came in)
        # and where tasks end (with theirs).
        here: _Place = (robot_room, way_in)
        places: list[_Place] = [here]
        legs: dict[_Place, list[Leg]] = {}
        pending: list[_Place] = [here]
        for first in self.first:
            if first is not None and (first.end, first.way_in) not in places:
                places.append((first.end, first.way_in))
                pending.append((first.end, first.way_in))
        while pending:
            place = pending.pop()
            legs[place] = [
                estimate_task(t, place[0], costs, keep_progress=False, way_in=place[1])
                for t in self.tasks
            ]
            for leg in legs[place]:
                if (leg.end, leg.way_in) not in places:
                    places.append((leg.end, leg.way_in))
                    pending.append((leg.end, leg.way_in))
        # Progress never costs more than starting the task over from where the robot is:
        # the robot could always redo the subtask.  Without this, a learned cost of the
        # module in progress (e.g. go_to_room from the corridor, a mean over every door
        # the robot came out of) could price the current task above the same task
        # claimed afresh, and every re-plan would swap two tasks back and forth.
        self.first = [
            None if f is None or legs[here][j].steps < f.steps - _EPSILON else f
            for j, f in enumerate(self.first)
        ]
        self.places = places
        self.place_index = {p: i for i, p in enumerate(places)}
        self.legs = [[legs[p][j] for p in places] for j in range(n)]
        self.steps = [[leg.steps for leg in row] for row in self.legs]
        self.ends = [[self.place_index[(leg.end, leg.way_in)] for leg in row] for row in self.legs]
        self.least = [
            min(row if f is None else [*row, f.steps])
            for row, f in zip(self.steps, self.first, strict=True)
        ]
        self.deadline = [t.deadline_steps for t in self.tasks]
        self.rank = [t.rank for t in self.tasks]
        self.tier = [t.tier for t in self.tasks]
        self.one_tier = len(set(self.tier)) <= 1
        # Each task's steps and end place when it comes first (from the robot's room,
        # with its progress when it is the current task).
        self.first_steps = [
            self.steps[j][0] if f is None else f.steps for j, f in enumerate(self.first)
        ]
        self.first_end = [
            self.ends[j][0] if f is None else self.place_index[(f.end, f.way_in)]
            for j, f in enumerate(self.first)
        ]

    def leg(self, j: int, place: int, position: int) -> tuple[float, int, Leg]:
        """Steps, end place index and leg of task ``j`` at ``position`` from ``place``."""
        first = self.first[j]
        if position == 0 and place == 0 and first is not None:
            return first.steps, self.place_index[(first.end, first.way_in)], first
        leg = self.legs[j][place]
        return leg.steps, self.ends[j][place], leg

    def evaluate(self, order: Sequence[int]) -> tuple[tuple[int, float, float], list[PlannedTask]]:
        """The objective key of ``order`` (indices) and its planned tasks."""
        t = 0.0
        missed = 0
        lateness = 0.0
        place = 0
        planned: list[PlannedTask] = []
        for position, j in enumerate(order):
            steps, place_next, leg = self.leg(j, place, position)
            start = t
            t += steps
            over = t - self.deadline[j]
            if over > 0:
                missed += 1
                lateness += over
            planned.append(
                PlannedTask(
                    id=self.tasks[j].id,
                    start_steps=start,
                    pickup_steps=None if leg.pickup is None else start + leg.pickup,
                    finish_steps=t,
                    late=over > 0,
                )
            )
            place = place_next
        return (missed, lateness, t), planned

    def key(self, order: Sequence[int]) -> tuple[int, float, float]:
        """The objective key of ``order`` alone (no planned tasks: the hot path).

        The same sums as :meth:`evaluate`, in the same order, read straight from the
        tables (the search evaluates thousands of orders).
        """
        if not order:
            return (0, 0.0, 0.0)
        steps, ends, deadline = self.steps, self.ends, self.deadline
        j = order[0]
        t, place = self.first_steps[j], self.first_end[j]
        missed = 0
        lateness = 0.0
        over = t - deadline[j]
        if over > 0:
            missed += 1
            lateness += over
        for j in order[1:]:
            t += steps[j][place]
            place = ends[j][place]
            over = t - deadline[j]
            if over > 0:
                missed += 1
                lateness += over
        return (missed, lateness, t)

    def ranks(self, order: Sequence[int]) -> list[int]:
        """The tie-break: the Eq (3)-(4) ranks in planned order."""
        return [self.rank[j] for j in order]

    def feasible(self, order: Sequence[int]) -> bool:
        """True when the order keeps the tiers ascending."""
        if self.one_tier:
            return True
        tiers = [self.tier[j] for j in order]
        return tiers == sorted(tiers)


def rank_order(tasks: Sequence[OpenTask]) -> list[OpenTask]:
    """The Eq (3)-(4) order of the schedulable tasks, with the hard rules applied."""
    return sorted((t for t in tasks if not t.held), key=lambda t: (t.tier, t.rank))


# ---------------------------------------------------------------------------------------
# The exact search

_Layer = tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_], npt.NDArray[np.int64]]
_LAYERS: dict[int, list[_Layer]] = {}


def _layers(n: int) -> list[_Layer]:
    """The subsets of ``n`` tasks by size (1 … n): masks, membership, masks without each."""
    if n not in _LAYERS:
        masks = np.arange(1 << n, dtype=np.int64)
        bits = np.int64(1) << np.arange(n, dtype=np.int64)
        sizes = ((masks[:, None] & bits[None, :]) != 0).sum(axis=1)
        layers = []
        for size in range(1, n + 1):
            layer = masks[sizes == size]
            member = (layer[:, None] & bits[None, :]) != 0
            layers.append((layer, member, layer[:, None] ^ bits[None, :]))
        _LAYERS[n] = layers
    return _LAYERS[n]


def steps_to_go(table: _Table) -> npt.NDArray[np.float64]:
    """The fewest estimated steps to do each subset of the tasks from each place.

    ``h[mask, p]`` (Held-Karp, keeping the tier rule; deadlines ignored): a lower bound
    on the steps of every order of the tasks in ``mask`` started at place ``p``.
    """
    n = len(table.tasks)
    places = len(table.places)
    steps = np.array(table.steps, dtype=np.float64).reshape(n, places)
    ends = np.array(table.ends, dtype=np.int64).reshape(n, places)
    tiers = np.array(table.tier, dtype=np.int64)
    one_tier = bool((tiers == tiers[0]).all())
    h = np.full((1 << n, places), np.inf)
    h[0] = 0.0
    h_flat = h.reshape(-1)  # a view: rows written below are read through it
    for layer, member, before in _layers(n):
        eligible = member
        if not one_tier:
            tier_of = np.where(member, tiers[None, :], 9)
            eligible = member & (tier_of == tier_of.min(axis=1, keepdims=True))
        # cand[m, j, p] = steps[j, p] + h[mask m without j, where j ends from p]
        cand = steps + h_flat.take(before[:, :, None] * places + ends)
        h[layer] = np.where(eligible[:, :, None], cand, np.inf).min(axis=1)
    return h


class _Exact:
    def __init__(self, table: _Table, start: list[int]) -> None:
        self.table = table
        self.n = len(table.tasks)
        self.best_key = table.key(start)
        self.best = list(start)
        self.best_ranks = table.ranks(start)
        self.nodes = 0
        self.exhausted = False
        self.seen: dict[tuple[int, int], list[tuple[float, int, float]]] = {}
        # children in Eq (3)-(4) order, so the search meets orders in tie-break order
        self.by_rank = sorted(range(self.n), key=lambda j: table.rank[j])
        self.h = steps_to_go(table).tolist()
        self.full = (1 << self.n) - 1

    def run(self) -> None:
        self._dfs(0, 0, 0.0, 0, 0.0, [])

    def _dfs(
        self, mask: int, place: int, t: float, missed: int, lateness: float, prefix: list[int]
    ) -> None:
        table = self.table
        k = len(prefix)
        if k == self.n:
            key = (missed, lateness, t)
            ranks = table.ranks(prefix)
            if _better(key, ranks, self.best_key, self.best_ranks):
                self.best_key, self.best, self.best_ranks = key, list(prefix), ranks
            return
        self.nodes += 1
        if self.nodes > NODE_BUDGET:
            self.exhausted = True
            return
        # lower bound on the final value: each task starts where the robot is now or
        # where another task still to do ends; the steps to go are Held-Karp's
        rest = [j for j in self.by_rank if not mask >> j & 1]
        lb_missed = missed
        lb_late = lateness
        least = table.least
        deadline = table.deadline
        for j in rest:
            over = t + least[j] - deadline[j]
            if over > 0:
                lb_missed += 1
                lb_late += over
        lb_t = t if k == 0 else t + self.h[self.full ^ mask][place]
        best_missed, best_late, best_t = self.best_key
        if lb_missed != best_missed:
            if lb_missed > best_missed:
                return
        elif abs(lb_late - best_late) > _EPSILON:
            if lb_late > best_late:
                return
        elif lb_t > best_t + _EPSILON:
            return
        elif lb_t >= best_t - _EPSILON and table.ranks(prefix) > self.best_ranks[:k]:
            return  # at best as good as the best order, and later in the tie-break
        # dominance: an earlier (tie-break-better) prefix reached the same tasks and place
        # no later, with no more missed and no more lateness
        if k:
            labels = self.seen.setdefault((mask, place), [])
            for lt, lm, ll in labels:
                if lt <= t + _EPSILON and lm <= missed and ll <= lateness + _EPSILON:
                    return
            labels.append((t, missed, lateness))
        tier = min(table.tier[j] for j in rest)
        for j in rest:
            if table.tier[j] != tier:
                continue
            steps, end, _ = table.leg(j, place, k)
            finish = t + steps
            over = finish - table.deadline[j]
            prefix.append(j)
            if over > 0:
                self._dfs(mask | 1 << j, end, finish, missed + 1, lateness + over, prefix)
            else:
                self._dfs(mask | 1 << j, end, finish, missed, lateness, prefix)
            prefix.pop()
            if self.exhausted:
                return


# ---------------------------------------------------------------------------------------
# The horizon heuristic


def _improve(table: _Table, order: list[int], budget: int) -> list[int]:
    """Cheapest insertion, then moves of one task (or-opt) and swaps, first improvement.

    Starts from ``order`` (feasible) and only ever accepts a strictly better feasible
    order, so the result is never worse than ``order``.
    """
    best = list(order)
    best_key = table.key(best)
    evaluations = 0
    # cheapest insertion, tasks taken in Eq (3)-(4) order
    built: list[int] = []
    for j in order:
        options = []
        for i in range(len(built) + 1):
            candidate = [*built[:i], j, *built[i:]]
            if table.feasible(candidate):
                options.append((table.key(candidate), i, candidate))
                evaluations += 1
        built = min(options)[2]
    inserted = table.key(built)
    if inserted < best_key:
        best, best_key = built, inserted
    improved = True
    n = len(best)
    while improved and evaluations < budget:
        improved = False
        for a in range(n):
            for b in range(n):
                if a == b:
                    continue
                moved = list(best)
                moved.insert(b, moved.pop(a))
                swapped = list(best)
                swapped[a], swapped[b] = swapped[b], swapped[a]
                for candidate in (moved, swapped):
                    if not table.feasible(candidate):
                        continue
                    evaluations += 1
                    key = table.key(candidate)
                    if key < best_key:
                        best, best_key, improved = candidate, key, True
                        break
                if improved or evaluations >= budget:
                    break
            if improved or evaluations >= budget:
                break
    return best


# ---------------------------------------------------------------------------------------
# The entry point


def plan_sequence(
    tasks: Sequence[OpenTask],
    robot_room: str | None,
    costs: TravelCosts,
    *,
    exact_limit: int = EXACT_LIMIT,
    horizon: int = HORIZON,
    way_in: str | None = None,
) -> SequencePlan:
    """The best order of ``tasks`` by its estimates (see the module docstring);
    ``way_in``: the way the robot came into ``robot_room``, when known."""
    ordered = rank_order(tasks)
    if not ordered:
        return SequencePlan((), Objective(0, 0.0, 0.0), SequenceReason.NOTHING)
    if len(ordered) <= exact_limit:
        table = _Table(ordered, robot_room, costs, way_in)
        start = list(range(len(ordered)))
        search = _Exact(table, start)
        search.run()
        key, planned = table.evaluate(search.best)
        reason = SequenceReason.BUDGET if search.exhausted else SequenceReason.EXACT
        return SequencePlan(tuple(planned), Objective(*key), reason, search.nodes)
    head, tail = ordered[:horizon], ordered[horizon:]
    table = _Table(head, robot_room, costs, way_in)
    best = _improve(table, list(range(len(head))), MOVE_BUDGET)
    key, planned = table.evaluate(best)
    rest = tuple(PlannedTask(t.id, None, None, None, None) for t in tail)
    return SequencePlan((*planned, *rest), Objective(*key), SequenceReason.HORIZON)


def plan_of_order(
    tasks: Sequence[OpenTask],
    order: Sequence[int],
    robot_room: str | None,
    costs: TravelCosts,
    way_in: str | None = None,
) -> SequencePlan:
    """The estimates of doing ``tasks`` in the order of the ids ``order`` (for callers
    comparing an order of their own, e.g. going on with the robot's current plan)."""
    by_id = {t.id: t for t in tasks}
    t = 0.0
    missed = 0
    lateness = 0.0
    place, came_in = robot_room, way_in
    planned: list[PlannedTask] = []
    # The same legs, summed in the same order, as _Table.evaluate (task after task
    # instead of every task from every place: one order is priced, not searched).
    for position, task_id in enumerate(order):
        task = by_id[task_id]
        leg = estimate_task(task, place, costs, keep_progress=False, way_in=came_in)
        if position == 0 and task.current and task.module_index > 0:
            going = estimate_task(task, place, costs, keep_progress=True, way_in=came_in)
            if not leg.steps < going.steps - _EPSILON:
                leg = going  # progress never costs more than starting over (_Table)
        start = t
        t += leg.steps
        over = t - task.deadline_steps
        if over > 0:
            missed += 1
            lateness += over
        planned.append(
            PlannedTask(
                id=task.id,
                start_steps=start,
                pickup_steps=None if leg.pickup is None else start + leg.pickup,
                finish_steps=t,
                late=over > 0,
            )
        )
        place, came_in = leg.end, leg.way_in
    return SequencePlan(tuple(planned), Objective(missed, lateness, t), SequenceReason.GIVEN)


def evaluate_order(
    tasks: Sequence[OpenTask],
    order: Sequence[int],
    robot_room: str | None,
    costs: TravelCosts,
    way_in: str | None = None,
) -> Objective:
    """The objective of doing ``tasks`` in the order of the ids ``order``."""
    return plan_of_order(tasks, order, robot_room, costs, way_in).objective


@dataclass(frozen=True, slots=True)
class Eq34:
    """What no adjustment ranks by (Eq 3-4's weights), to replay its greedy choices."""

    alpha: float = 1.0
    beta: float = 0.5
    lam: float = 0.3


def greedy_order(
    tasks: Sequence[OpenTask],
    robot_room: str | None,
    costs: TravelCosts,
    weights: Eq34,
    way_in: str | None = None,
) -> list[int]:
    """The order no adjustment would take, by the estimates: task ids.

    Without adjustment the robot finishes what it has begun, then at each boundary
    claims the task Eq (3)-(4) ranks first with the robot where the last one ended (the
    location term λ favours tasks from that room).  Replayed here over ``tasks`` only:
    each choice recomputes Eq (3) over the tasks still open at the time the estimates
    say it is made (seconds to the deadline clipped at 0 over their largest, the rank in
    submission order — ``submitted`` — over the largest); the hard rules' tiers first
    (a carried task, Critical, normal, Minor: the feedback term).
    """
    left = rank_order(tasks)
    order: list[int] = []
    current = [t for t in left if t.current]
    elapsed = 0.0
    place, came_in = robot_room, way_in
    if current:
        leg = estimate_task(current[0], place, costs, keep_progress=True, way_in=came_in)
        elapsed, place, came_in = leg.steps, leg.end, leg.way_in
        order.append(current[0].id)
        left = [t for t in left if t is not current[0]]
    while left:
        remaining = [max(0.0, t.deadline_steps - elapsed) for t in left]
        t_max = max(remaining)
        by_submission = sorted(range(len(left)), key=lambda i: left[i].submitted)
        o_rank = {i: r for r, i in enumerate(by_submission)}
        o_max = len(left) - 1
        tier = min(t.tier for t in left)
        best: tuple[float, int] | None = None
        pick = 0
        for i, t in enumerate(left):
            if t.tier != tier:
                continue
            deadline = weights.alpha * (1.0 - remaining[i] / t_max) if t_max > 0 else weights.alpha
            rank = weights.beta * (1.0 - o_rank[i] / o_max) if o_max > 0 else weights.beta
            location = weights.lam if t.from_room is not None and t.from_room == place else 0.0
            key = (-(deadline + rank + location), t.submitted)
            if best is None or key < best:
                best, pick = key, i
        chosen = left.pop(pick)
        leg = estimate_task(chosen, place, costs, keep_progress=False, way_in=came_in)
        elapsed += leg.steps
        place, came_in = leg.end, leg.way_in
        order.append(chosen.id)
    return order


def gains_over(plan: Objective, going_on: Objective, margin_steps: float) -> bool:
    """True when ``plan`` is better than ``going_on`` by more than the margin (hysteresis).

    A deadline more met always counts; otherwise less lateness, or (lateness equal
    within the margin) fewer steps, by more than ``margin_steps``.
    """
    if plan.missed != going_on.missed:
        return plan.missed < going_on.missed
    if plan.lateness_steps < going_on.lateness_steps - margin_steps:
        return True
    if plan.lateness_steps > going_on.lateness_steps + margin_steps:
        return False
    if plan.lateness_steps > going_on.lateness_steps:
        return False  # more lateness: never adopted for fewer steps
    return plan.total_steps < going_on.total_steps - margin_steps


__all__ = [
    "EXACT_LIMIT",
    "HORIZON",
    "MOVE_BUDGET",
    "Eq34",
    "Leg",
    "Objective",
    "OpenTask",
    "PlannedTask",
    "SequencePlan",
    "SequenceReason",
    "estimate_task",
    "evaluate_order",
    "gains_over",
    "greedy_order",
    "plan_of_order",
    "plan_sequence",
    "rank_order",
]
