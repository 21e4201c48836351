"""Recompute Eq (3)-(4) priorities and the dispatch order for 10,000 open tasks.

The vectorised (numpy) path against the plain per-task loop, in the same run, on the
same queue.  Prints a table, then one line of JSON with the figures (last stdout line).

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

from app.scheduler.model import DeliveryStatus, FeedbackKind, QueueEntry
from app.scheduler.priority import (
    PriorityWeights,
    QueueArrays,
    dispatch_order,
    dispatch_order_arrays,
    priority_arrays,
    priority_components,
)

ROOMS = ["room1", "room2", "room3", "room4"]
TARGET_MS = 20.0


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
                user_id=rng.randint(1, 50),
                command="deliver",
                from_room=src,
                to_room=dst,
                deadline=now + timedelta(seconds=rng.uniform(-600, 7200)),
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


def timed(fn: Callable[[], object], repeat: int) -> list[float]:
    fn()  # warm-up
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1000.0)
    return samples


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
            }
        )
    )


if __name__ == "__main__":
    main()
