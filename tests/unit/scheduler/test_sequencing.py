"""The sequence optimiser: exact against brute force, the horizon never worse than Eq 3-4."""

from __future__ import annotations

import random
from dataclasses import replace
from datetime import timedelta
from itertools import pairwise, permutations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.scheduler import library as lib
from app.scheduler.estimates import LegKind, MapPrior, TravelCosts, way_in_after
from app.scheduler.model import DeliveryStatus, Order, Plan, QueueEntry, TravelStat
from app.scheduler.ranking import Ranking
from app.scheduler.sequencing import (
    Eq34,
    OpenTask,
    SequenceReason,
    _better,
    _Table,
    estimate_task,
    evaluate_order,
    greedy_order,
    plan_of_order,
    plan_sequence,
    rank_order,
)
from tests.unit.scheduler.support import default_library
from tests.unit.scheduler.test_priority import NOW, W

ROOMS = ("room1", "room2", "room3", "room4")
PLACES = (*ROOMS, "corridor")
DELIVER = lib.parse_definition(default_library()["deliver"], frozenset(PLACES))


def deliver(from_room: str, to_room: str) -> Plan:
    return lib.expand("deliver", 1, DELIVER, from_room=from_room, to_room=to_room)


@st.composite
def costs(draw: st.DrawFn) -> TravelCosts:
    """Learned costs per (origin, room): integer means, so the orders' sums are exact."""
    stats = {}
    for origin in (*PLACES, "unknown"):
        for room in ROOMS:
            if draw(st.booleans()):
                stats[(origin, room)] = TravelStat(draw(st.integers(40, 600)) * 1.0, 1_000_000)
    return TravelCosts(stats)


@st.composite
def instances(draw: st.DrawFn, size: tuple[int, int]) -> tuple[list[OpenTask], str]:
    n = draw(st.integers(*size))
    tasks = []
    current = draw(st.integers(-1, n - 1))
    for i in range(n):
        a, b = draw(st.permutations(ROOMS))[:2]
        plan = deliver(a, b)
        flag = draw(st.sampled_from(["none"] * 6 + ["critical", "minor", "held"]))
        is_current = i == current
        checkpoint = draw(st.integers(-1, 0)) if is_current else -1
        module_index = draw(st.integers(0, 1)) if is_current else 0
        tasks.append(
            OpenTask(
                id=i + 1,
                plan=plan,
                checkpoint=checkpoint,
                module_index=module_index,
                deadline_steps=draw(st.integers(300, 5000)) * 1.0,
                rank=draw(st.integers(0, 1000)) * 100 + i,
                critical=flag == "critical",
                minor=flag == "minor",
                held=flag == "held" and not is_current,
                current=is_current,
            )
        )
    return tasks, draw(st.sampled_from(PLACES))


def brute_force(tasks: list[OpenTask], room: str, travel: TravelCosts) -> tuple[int, ...]:
    """The best order by trying every one that keeps the hard rules."""
    ordered = rank_order(tasks)
    table = _Table(ordered, room, travel)
    best: tuple[object, ...] | None = None
    best_order: tuple[int, ...] = ()
    for order in permutations(range(len(ordered))):
        if not table.feasible(order):
            continue
        value = (table.key(order), table.ranks(order))
        if best is None or value < best:
            best, best_order = value, order
    return tuple(ordered[j].id for j in best_order)


@settings(max_examples=150, deadline=None)
@given(instances((1, 6)), costs())
def test_exact_order_equals_brute_force(
    instance: tuple[list[OpenTask], str], travel: TravelCosts
) -> None:
    tasks, room = instance
    plan = plan_sequence(tasks, room, travel)
    assert plan.order == brute_force(tasks, room, travel)
    assert plan.reason in (SequenceReason.EXACT, SequenceReason.NOTHING)


@settings(max_examples=100, deadline=None)
@given(instances((4, 9)), costs(), st.integers(2, 6))
def test_horizon_is_never_worse_than_the_eq34_order(
    instance: tuple[list[OpenTask], str], travel: TravelCosts, horizon: int
) -> None:
    tasks, room = instance
    plan = plan_sequence(tasks, room, travel, exact_limit=1, horizon=horizon)
    ordered = rank_order(tasks)
    if len(ordered) <= 1:
        return
    head = [t.id for t in ordered[:horizon]]
    baseline = evaluate_order(tasks, head, room, travel)
    assert plan.reason is SequenceReason.HORIZON
    assert plan.objective.key() <= baseline.key()
    assert sorted(plan.order) == sorted(t.id for t in ordered)
    beyond = plan.tasks[len(head) :]
    assert all(t.finish_steps is None for t in beyond)


def task(
    i: int,
    a: str,
    b: str,
    deadline: float,
    *,
    critical: bool = False,
    minor: bool = False,
    held: bool = False,
) -> OpenTask:
    return OpenTask(
        id=i,
        plan=deliver(a, b),
        checkpoint=-1,
        deadline_steps=deadline,
        rank=i,
        critical=critical,
        minor=minor,
        held=held,
    )


def test_chaining_saves_steps_and_the_plan_says_when() -> None:
    # By Eq 3-4: room1→room2, then room3→room4, then room2→room3; chaining the second
    # and the third saves the trip out of room2 and back.
    tasks = [
        task(1, "room1", "room2", 9000),
        task(2, "room3", "room4", 9500),
        task(3, "room2", "room3", 10000),
    ]
    plan = plan_sequence(tasks, "corridor", TravelCosts())
    assert plan.order == (1, 3, 2)
    assert plan.reason is SequenceReason.EXACT
    eq34 = evaluate_order(tasks, [1, 2, 3], "corridor", TravelCosts())
    assert plan.objective.total_steps < eq34.total_steps - 200
    starts = [t.start_steps for t in plan.tasks]
    finishes = [t.finish_steps for t in plan.tasks]
    assert starts[0] == 0 and starts[1:] == finishes[:-1]
    for t in plan.tasks:
        assert t.start_steps is not None and t.pickup_steps is not None
        assert t.finish_steps is not None and t.start_steps < t.pickup_steps < t.finish_steps


def test_deadlines_come_before_steps() -> None:
    # Chaining 1→3 is shorter, but task 2's deadline is met only if it goes second.
    tasks = [
        task(1, "room1", "room2", 9000),
        task(2, "room3", "room4", 1200),
        task(3, "room2", "room3", 10000),
    ]
    plan = plan_sequence(tasks, "corridor", TravelCosts())
    assert plan.objective.missed == 0
    assert plan.order.index(2) < 2


def test_critical_first_minor_last_held_not_scheduled_carried_before_all() -> None:
    carried = OpenTask(
        id=9,
        plan=deliver("room4", "room1"),
        checkpoint=0,
        deadline_steps=99_000,
        rank=8,
        current=True,
    )
    tasks = [
        task(1, "room1", "room2", 500, minor=True),
        task(2, "room3", "room4", 9000),
        task(3, "room2", "room3", 10000, critical=True),
        task(4, "room1", "room3", 800, held=True),
        carried,
    ]
    plan = plan_sequence(tasks, "room4", TravelCosts())
    assert plan.order == (9, 3, 2, 1)
    assert plan.tasks[0].pickup_steps is None  # its parcel is already aboard


def test_twin_tasks_do_not_trade_places_mid_leg() -> None:
    # The robot left room1 for room3 (go_to_room under way) for task 1; task 2 goes
    # the same way.  Going on must stay at least as good as switching to the twin.
    prior = MapPrior.from_lengths({("corridor", "room3"): 100.0, ("room1", "room3"): 300.0})
    current = OpenTask(
        id=1,
        plan=deliver("room3", "room1"),
        checkpoint=-1,
        module_index=1,
        deadline_steps=9000,
        rank=0,
        current=True,
    )
    twin = OpenTask(
        id=2, plan=deliver("room3", "room1"), checkpoint=-1, deadline_steps=9000, rank=1
    )
    plan = plan_sequence([current, twin], "corridor", TravelCosts(prior=prior))
    assert plan.order == (1, 2)


def test_progress_never_costs_more_than_starting_the_task_over() -> None:
    # The robot has navigated out for task 1 and stands in the corridor.  The learned
    # go_to_room(room1) from the corridor is a mean over every door it came out of
    # (500 steps); the leg from the corridor into room1 is 180.  Going on with task 1
    # must not look 320 steps dearer than claiming task 1 afresh from the same place,
    # or every re-plan would swap task 1 for task 2 and back.
    costs = TravelCosts({("corridor", "room1"): TravelStat(500.0, 1000)})
    current = OpenTask(
        id=1,
        plan=deliver("room1", "room2"),
        checkpoint=-1,
        module_index=1,
        deadline_steps=9000,
        rank=0,
        current=True,
    )
    afresh = replace(current, module_index=0, current=False)
    other = task(2, "room3", "room4", 9500)
    going = evaluate_order([current, other], [1, 2], "corridor", costs)
    restart = evaluate_order([afresh, other], [1, 2], "corridor", costs)
    assert going.total_steps <= restart.total_steps
    switched = evaluate_order([current, other], [2, 1], "corridor", costs)
    plan = plan_sequence([current, other], "corridor", costs)
    assert plan.objective.total_steps <= min(going.total_steps, switched.total_steps)


@st.composite
def float_costs(draw: st.DrawFn) -> TravelCosts:
    """Learned costs with fractional means (float sums depend on their order)."""
    stats = {}
    for origin in (*PLACES, "unknown"):
        for room in ROOMS:
            if draw(st.booleans()):
                stats[(origin, room)] = TravelStat(draw(st.floats(40.0, 600.0)), 3)
    return TravelCosts(stats)


@settings(max_examples=150, deadline=None)
@given(instances((1, 8)), float_costs(), st.randoms(use_true_random=False))
def test_the_search_key_equals_the_full_evaluation(
    instance: tuple[list[OpenTask], str], travel: TravelCosts, rnd: random.Random
) -> None:
    # The searches read the key from the tables directly; it must be the planned
    # tasks' own sums, bit for bit, on any order (feasible or not).
    tasks, room = instance
    table = _Table(rank_order(tasks), room, travel)
    for _ in range(5):
        order = list(range(len(table.tasks)))
        rnd.shuffle(order)
        assert table.key(order) == table.evaluate(order)[0]
        # an order priced alone (task after task, no table) is the same, bit for bit
        given = plan_of_order(tasks, [table.tasks[j].id for j in order], room, travel)
        assert given.objective.key() == table.key(order)
        assert list(given.tasks) == table.evaluate(order)[1]
        tiers = [table.tier[j] for j in order]
        assert table.feasible(order) == all(a <= b for a, b in pairwise(tiers))


# ---------------------------------------------------------------------------------------
# The way into a room


def test_way_in_after_is_the_room_the_last_leg_left() -> None:
    def done(module: str, started_in: str, **params: str) -> tuple[str, dict[str, object]]:
        return ("module_done", {"module": module, "started_in": started_in, "params": params})

    assert way_in_after([("claimed", {"robot_room": "room4", "way_in": "room2"})]) == "room2"
    assert way_in_after([("claimed", {"robot_room": "room4"})]) is None
    history = [
        ("claimed", {"robot_room": "corridor"}),
        done("go_to_room", "corridor", room="room3"),
    ]
    assert way_in_after(history) == "corridor"  # from the corridor's start
    history += [
        done("find_object", "room3"),
        ("checkpoint", {}),
        done("navigate", "room3"),
        done("go_to_room", "corridor", room="room1"),
        done("release_object", "room1"),
    ]
    assert way_in_after(history) == "room3"
    assert way_in_after([*history, ("resumed", {})]) is None


def test_a_leg_and_a_search_are_priced_by_the_way_in_blended_with_the_room_only_mean() -> None:
    stats = {
        ("chained:room4", "find_object"): TravelStat(60.0, 9),
        ("chained:room4<room2", "find_object"): TravelStat(160.0, 3),
        ("loaded:room4", "room1"): TravelStat(420.0, 9),
        ("empty:room4<room2", "room1"): TravelStat(620.0, 1),  # the other kind's runs count
    }
    costs = TravelCosts(stats)
    chained = (90.0 + 9 * 60.0) / 10  # the module prior blended with the room's mean
    assert costs.find("room4", chained=True) == chained
    assert costs.find("room4", chained=True, way_in="room3") == chained  # not seen: the room's
    assert costs.find("room4", chained=True, way_in="room2") == (chained + 3 * 160.0) / 4
    leg = (240.0 + 9 * 420.0) / 10
    assert costs.leg(LegKind.LOADED, "room4", "room1") == leg
    assert costs.leg(LegKind.LOADED, "room4", "room1", "room2") == (leg + 620.0) / 2
    # a chained task from room4 costs what its way in says
    after_room2 = estimate_task(
        task(1, "room4", "room1", 9000), "room4", costs, keep_progress=False, way_in="room2"
    )
    after_room3 = estimate_task(
        task(1, "room4", "room1", 9000), "room4", costs, keep_progress=False, way_in="room3"
    )
    assert (
        after_room2.steps - after_room3.steps
        == (chained + 3 * 160.0) / 4 - chained + (leg + 620.0) / 2 - leg
    )
    assert after_room2.end == "room1" and after_room2.way_in == "room4"


def test_the_order_takes_the_chained_task_after_the_cheaper_way_in() -> None:
    # Both room2→room4 and room3→room4 end in room4, where room4→room1 can be chained.
    # After coming in from room2 the robot stands where leaving for room1 takes 400
    # steps more: the plan chains it after room3→room4, though by room alone either
    # way in is the same.
    stats = {
        ("loaded:room4<room2", "room1"): TravelStat(640.0, 50),
        ("loaded:room4<room3", "room1"): TravelStat(240.0, 50),
    }
    tasks = [
        task(1, "room3", "room4", 20_000),
        task(2, "room2", "room4", 20_000),
        task(3, "room4", "room1", 20_000),
    ]
    plan = plan_sequence(tasks, "corridor", TravelCosts(stats))
    assert plan.order.index(3) == plan.order.index(1) + 1
    # by room alone, every order costs the same: Eq (3)-(4)'s breaks the tie
    assert plan_sequence(tasks, "corridor", TravelCosts()).order == (1, 2, 3)


WAY_KINDS = ("empty", "loaded", "chained", "found")


@st.composite
def way_costs(draw: st.DrawFn) -> TravelCosts:
    """Learned legs and searches by room and by way in (integer means: exact sums)."""
    stats = {}
    ways = (*ROOMS, "corridor")
    for kind in WAY_KINDS:
        for room in ROOMS:
            for target in ROOMS if kind in ("empty", "loaded") else ("find_object",):
                if target == room:
                    continue
                if draw(st.booleans()):
                    mean = draw(st.integers(40, 600)) * 1.0
                    stats[(f"{kind}:{room}", target)] = TravelStat(mean, 1_000_000)
                way = draw(st.sampled_from(ways))
                if way != room and draw(st.booleans()):
                    mean = draw(st.integers(40, 600)) * 1.0
                    stats[(f"{kind}:{room}<{way}", target)] = TravelStat(mean, 1_000_000)
    return TravelCosts(stats)


def chain_value(
    tasks: list[OpenTask], order: tuple[int, ...], room: str, way: str | None, travel: TravelCosts
) -> tuple[int, float, float]:
    """An order's value priced task after task with :func:`estimate_task` (no table)."""
    t, missed, late = 0.0, 0, 0.0
    place: str | None = room
    came_in = way
    for position, task_ in enumerate(tasks[j] for j in order):
        leg = estimate_task(task_, place, travel, keep_progress=False, way_in=came_in)
        if position == 0 and task_.current and task_.module_index > 0:
            going = estimate_task(task_, place, travel, keep_progress=True, way_in=came_in)
            if going.steps <= leg.steps + 1e-6:
                leg = going
        t += leg.steps
        place, came_in = leg.end, leg.way_in
        if t > task_.deadline_steps:
            missed, late = missed + 1, late + (t - task_.deadline_steps)  # as the table sums
    return (missed, late, t)


@settings(max_examples=150, deadline=None)
@given(instances((1, 6)), way_costs(), st.sampled_from((*PLACES, None)))
def test_exact_order_with_ways_in_equals_brute_force_priced_task_by_task(
    instance: tuple[list[OpenTask], str], travel: TravelCosts, way: str | None
) -> None:
    tasks, room = instance
    plan = plan_sequence(tasks, room, travel, way_in=way)
    ordered = rank_order(tasks)
    valued = [
        (chain_value(ordered, order, room, way, travel), [ordered[j].rank for j in order], order)
        for order in permutations(range(len(ordered)))
        if [ordered[j].tier for j in order] == sorted(ordered[j].tier for j in order)
    ]
    # Deadlines missed, then lateness, then steps; sums within 1e-6 are equal (the same
    # legs added in another order differ by float rounding), as in the search, and
    # Eq (3)-(4)'s ranks break the tie.
    best = valued[0]
    for candidate in valued[1:]:
        if _better(candidate[0], candidate[1], best[0], best[1]):
            best = candidate
    assert plan.order == tuple(ordered[j].id for j in best[2])
    assert plan.objective.key() == pytest.approx(best[0])


@settings(max_examples=100, deadline=None)
@given(instances((4, 9)), way_costs(), st.integers(2, 6), st.sampled_from((*ROOMS, None)))
def test_horizon_with_ways_in_is_never_worse_than_the_eq34_order(
    instance: tuple[list[OpenTask], str], travel: TravelCosts, horizon: int, way: str | None
) -> None:
    tasks, room = instance
    plan = plan_sequence(tasks, room, travel, exact_limit=1, horizon=horizon, way_in=way)
    ordered = rank_order(tasks)
    if len(ordered) <= 1:
        return
    head = [t.id for t in ordered[:horizon]]
    assert plan.objective.key() <= evaluate_order(tasks, head, room, travel, way).key()


# ---------------------------------------------------------------------------------------
# What no adjustment would do


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(30, 3000), st.permutations(ROOMS)), min_size=1, max_size=7),
    st.sampled_from(PLACES),
)
def test_the_greedy_order_replays_eq34_claim_by_claim(
    drawn: list[tuple[int, list[str]]], room: str
) -> None:
    # No adjustment claims the top ready task of Ranking with the robot where the last
    # one ended, the clock moved on by the steps it took; greedy_order replays that from
    # the estimates.  Step 0.5 s and integer estimates: exact sums.
    step_s = 0.5
    entries = [
        QueueEntry(
            id=i + 1,
            order=Order(
                user_id=1,
                command="deliver",
                from_room=rooms[0],
                to_room=rooms[1],
                deadline=NOW + timedelta(seconds=due),
            ),
            status=DeliveryStatus.QUEUED,
            feedback=None,
            hold_until=None,
            robot_id=None,
            lease_expires_at=None,
            checkpoint=-1,
            late=False,
        )
        for i, (due, rooms) in enumerate(drawn)
    ]
    costs = TravelCosts()
    tasks = [
        OpenTask(
            id=e.id,
            plan=deliver(e.order.from_room or "", e.order.to_room),
            checkpoint=-1,
            deadline_steps=due / step_s,
            rank=e.id,
            from_room=e.order.from_room,
            submitted=e.id,
        )
        for e, (due, _) in zip(entries, drawn, strict=True)
    ]
    by_id = {t.id: t for t in tasks}
    expected = []
    now, here = NOW, room
    left = list(entries)
    while left:
        top = Ranking.compute(left, now, {here}, W).ready()[0]
        expected.append(top)
        leg = estimate_task(by_id[top], here, costs, keep_progress=False)
        now += timedelta(seconds=leg.steps * step_s)
        here = next(e.order.to_room for e in left if e.id == top)
        left = [e for e in left if e.id != top]
    assert greedy_order(tasks, room, costs, Eq34(W.alpha, W.beta, W.lam)) == expected


def test_room_only_costs_drop_every_way_in_key_and_nothing_else() -> None:
    stats = {
        ("chained:room4", "find_object"): TravelStat(60.0, 9),
        ("chained:room4<room2", "find_object"): TravelStat(160.0, 3),
        ("loaded:room4<room2", "room1"): TravelStat(620.0, 1),
    }
    costs = TravelCosts(stats)
    room_only = costs.room_only()
    assert room_only is not None
    assert dict(room_only.stats) == {("chained:room4", "find_object"): TravelStat(60.0, 9)}
    assert room_only.find("room4", chained=True, way_in="room2") == costs.find(
        "room4", chained=True
    )
    assert room_only.room_only() is None  # nothing left to drop
