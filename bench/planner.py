"""Recompute Eq (3)-(4) priorities and the dispatch order for 10,000 open tasks; time
the sequence optimiser's decision with 7, 10 and 10,000 open tasks.

The vectorised (numpy) path against the plain per-task loop, in the same run, on the
same queue.  A decision of the optimiser is what a robot's decision does
(``app/scheduler/dispatch.py``): the Eq (3)-(4) ``Ranking`` of the whole queue from its
entries, its ready tasks best first, and ``plan_sequence`` over the top ones (exact up
to 10, the horizon beyond, the robot's way into its room known) with, as at a fresh
claim, the greedy order no adjustment would take and the best order by room-only
estimates priced beside it (learned legs by room and by way in); timed against the
ranking alone in the same run.
Prints tables, then one line of JSON with the figures (last stdout line).

    .venv/bin/python bench/planner.py [--tasks 10000] [--repeat 30]
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta

import numpy as np

from app.scheduler import library as lib
from app.scheduler.dispatch import LOOKAHEAD
from app.scheduler.estimates import TravelCosts
from app.scheduler.model import DeliveryStatus, FeedbackKind, Order, Plan, QueueEntry, TravelStat
from app.scheduler.priority import (
    PriorityWeights,
    QueueArrays,
    dispatch_order,
    dispatch_order_arrays,
    priority_arrays,
    priority_components,
)
from app.scheduler.ranking import Ranking
from app.scheduler.sequencing import Eq34, OpenTask, greedy_order, plan_of_order, plan_sequence

DELIVER = {
    "subtasks": [
        {
            "name": "pick_up",
            "modules": [
                {"module": "navigate", "params": {}},
                {"module": "go_to_room", "params": {"room": "$from"}},
                {"module": "find_object", "params": {}},
            ],
        },
        {
            "name": "drop_off",
            "modules": [
                {"module": "navigate", "params": {}},
                {"module": "go_to_room", "params": {"room": "$to"}},
                {"module": "release_object", "params": {}},
            ],
        },
    ]
}

ROOMS = ["room1", "room2", "room3", "room4"]
TARGET_MS = 20.0
DECISION_TARGETS_MS = {7: 5.0, 10: 5.0, 10_000: 20.0}
STEP_S = 0.064


def make_queue(n: int, now: datetime, seed: int = 1) -> list[QueueEntry]:
    rng = random.Random(seed)
    queue = []
    for task_id in range(1, n + 1):
        src, dst = rng.sample(ROOMS, 2)
        feedback = rng.choices(
            [None, FeedbackKind.WAIT, FeedbackKind.CRITICAL, FeedbackKind.MINOR],
            weights=[85, 5, 5, 5],
        )[0]
        queue.append(
            QueueEntry(
                id=task_id,
                order=Order(
                    user_id=rng.randint(1, 50),
                    command="deliver",
                    from_room=src,
                    to_room=dst,
                    deadline=now + timedelta(seconds=rng.uniform(-600, 7200)),
                ),
                status=DeliveryStatus.WAITING
                if feedback is FeedbackKind.WAIT
                else DeliveryStatus.QUEUED,
                feedback=feedback,
                hold_until=now + timedelta(seconds=300) if feedback is FeedbackKind.WAIT else None,
                robot_id=None,
                lease_expires_at=None,
                checkpoint=-1,
                late=False,
            )
        )
    return queue


def timed(
    fn: Callable[[], object], repeat: int, clock: Callable[[], float] = time.perf_counter
) -> list[float]:
    fn()  # warm-up
    samples = []
    for _ in range(repeat):
        start = clock()
        fn()
        samples.append((clock() - start) * 1000.0)
    return samples


def decision_bench(n: int, now: datetime, repeat: int) -> dict[str, float | int | bool | str]:
    """One optimiser decision on ``n`` open tasks, against the Eq (3)-(4) ranking alone."""
    weights = PriorityWeights()
    queue = make_queue(n, now, seed=n)
    rooms = {"room2"}
    subtasks = lib.parse_definition(DELIVER, [*ROOMS, "corridor"])
    plans: dict[tuple[str | None, str], Plan] = {}
    for e in queue:
        key = (e.order.from_room, e.order.to_room)
        if key not in plans:
            plans[key] = lib.expand(
                "deliver", 1, subtasks, from_room=e.order.from_room, to_room=e.order.to_room
            )
    # learned legs by room and by way in (a warm robot's), so a fresh claim also searches
    # the room-only order (app/scheduler/dispatch.py)
    stats = {}
    for a in ROOMS:
        for b in ROOMS:
            if a != b:
                stats[(f"loaded:{a}", b)] = TravelStat(250.0 + 10 * len(stats), 5)
                stats[(f"loaded:{a}<{b}", b)] = TravelStat(300.0, 1)
    costs = TravelCosts(stats)

    by_id = {e.id: e for e in queue}

    def rank() -> tuple[Ranking, list[int]]:
        # What a robot's decision does first (app/scheduler/dispatch.py): rank the whole
        # queue, read its ready tasks best first, keep the top LOOKAHEAD.
        ranking = Ranking.compute(queue, now, rooms, weights)
        return ranking, ranking.ready()[:LOOKAHEAD]

    def decide() -> object:
        ranking, top = rank()
        positions = ranking.positions()
        tasks = []
        for delivery_id in top:
            e = by_id[delivery_id]
            tasks.append(
                OpenTask(
                    id=e.id,
                    plan=plans[(e.order.from_room, e.order.to_room)],
                    checkpoint=-1,
                    deadline_steps=(e.order.deadline - now).total_seconds() / STEP_S,
                    rank=positions[e.id][0],
                    critical=e.feedback is FeedbackKind.CRITICAL,
                    minor=e.feedback is FeedbackKind.MINOR,
                    from_room=e.order.from_room,
                    submitted=positions[e.id][1].order_rank,
                )
            )
        # a fresh claim: the plan, and what no adjustment would do, priced the same way
        # (the robot came into room2 from room1)
        plan = plan_sequence(tasks, "room2", costs, way_in="room1")
        eq34 = Eq34(weights.alpha, weights.beta, weights.lam)
        greedy = greedy_order(tasks, "room2", costs, eq34, "room1")
        plan_of_order(tasks, greedy, "room2", costs, "room1")
        room_only = costs.room_only()
        if room_only is not None:
            order = plan_sequence(tasks, "room2", room_only).order
            plan_of_order(tasks, order, "room2", costs, "room1")
        return plan

    ranking = statistics.median(timed(rank, repeat))
    samples = timed(decide, repeat)
    decision = statistics.median(samples)
    # CPU time of this process: what the decision costs, whatever else the cores run
    cpu = statistics.median(timed(decide, repeat, time.process_time))
    plan = decide()
    target = DECISION_TARGETS_MS.get(n, TARGET_MS)
    return {
        "tasks": n,
        "ranking_ms": round(ranking, 3),
        "decision_ms": round(decision, 3),
        "decision_max_ms": round(max(samples), 3),
        "decision_cpu_ms": round(cpu, 3),
        "ratio": round(decision / ranking, 1),
        "reason": plan.reason.value,  # type: ignore[attr-defined]
        "target_ms": target,
        "met": decision <= target,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--tasks", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=30)
    args = parser.parse_args()
    now = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
    weights = PriorityWeights()
    queue = make_queue(args.tasks, now)
    rooms = {"room2"}

    def loop() -> list[int]:
        comps = priority_components(queue, now, rooms, weights)
        return dispatch_order(queue, comps, now)

    arrays = QueueArrays.from_entries(queue)

    def vectorised() -> np.ndarray:
        return dispatch_order_arrays(arrays, priority_arrays(arrays, now, rooms, weights))

    def vectorised_with_build() -> np.ndarray:
        a = QueueArrays.from_entries(queue)
        return dispatch_order_arrays(a, priority_arrays(a, now, rooms, weights))

    assert np.array_equal(vectorised(), np.asarray(loop())), "the two paths disagree"
    rows = {
        "plain loop": timed(loop, args.repeat),
        "vectorised (columns kept)": timed(vectorised, args.repeat),
        "vectorised (+ build columns)": timed(vectorised_with_build, args.repeat),
    }
    print(f"Eq (3)-(4) + dispatch order, {args.tasks} open tasks, {args.repeat} runs each")
    print(f"{'path':<30} {'median ms':>10} {'min ms':>8} {'max ms':>8}")
    for name, samples in rows.items():
        print(
            f"{name:<30} {statistics.median(samples):>10.3f} "
            f"{min(samples):>8.3f} {max(samples):>8.3f}"
        )
    loop_ms = statistics.median(rows["plain loop"])
    vec_ms = statistics.median(rows["vectorised (columns kept)"])
    build_ms = statistics.median(rows["vectorised (+ build columns)"])
    print(f"speed-up (columns kept): {loop_ms / vec_ms:.1f}x; target < {TARGET_MS} ms")
    decisions = [decision_bench(n, now, args.repeat) for n in (7, 10, args.tasks)]
    print()
    print(f"Sequence optimiser decision (ranking + plan_sequence), {args.repeat} runs each")
    print(
        f"{'open tasks':>10} {'ranking ms':>11} {'decision ms':>12} {'cpu ms':>7} "
        f"{'ratio':>6} {'how':>8}"
    )
    for d in decisions:
        print(
            f"{d['tasks']:>10} {d['ranking_ms']:>11.3f} {d['decision_ms']:>12.3f} "
            f"{d['decision_cpu_ms']:>7.3f} {d['ratio']:>6} {d['reason']:>8}  "
            f"target <= {d['target_ms']} ms"
        )
    print(
        json.dumps(
            {
                "bench": "planner",
                "tasks": args.tasks,
                "loop_ms": round(loop_ms, 3),
                "vectorised_ms": round(vec_ms, 3),
                "vectorised_with_build_ms": round(build_ms, 3),
                "speedup": round(loop_ms / vec_ms, 1),
                "target_ms": TARGET_MS,
                "met": build_ms < TARGET_MS,
                "decisions": decisions,
                "decisions_met": all(d["met"] for d in decisions),
            }
        )
    )


if __name__ == "__main__":
    main()
