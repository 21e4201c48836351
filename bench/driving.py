"""Deliveries in the simulator, from sensors only: all room pairs and random starts.

For every ordered pair of rooms, one delivery from the corridor start (seed ``--seed``);
then ``--random`` deliveries from random free poses with the room unknown
(:func:`app.robot.driver.random_task`, seeds 0..N-1).  A delivery counts when the parcel
gripped in the departure room lies, released, inside the destination room (ground
truth).  Prints a 4×4 table of steps, the random-start summary, and one line of JSON
(the last line of stdout).

    .venv/bin/python bench/driving.py [--seed 1] [--random 30]
"""

from __future__ import annotations

import argparse
import json
import time

from app.robot import Simulator, load_world
from app.robot.driver import deliver, random_task

PAIR_BUDGET = 1500
"""Steps allowed for one delivery from the corridor (see docs/BEHAVIOUR.md)."""
RANDOM_BUDGET = 3000
"""Steps allowed for one delivery from a random start with the room unknown."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--random", type=int, default=30)
    args = parser.parse_args()
    world = load_world()
    rooms = list(world.rooms)
    started = time.perf_counter()

    pairs: dict[str, dict[str, int | None]] = {}
    delivered_pairs = 0
    for a in rooms:
        pairs[a] = {}
        for b in rooms:
            if a == b:
                continue
            sim = Simulator(world, seed=args.seed, start="corridor")
            d = deliver(sim, a, b, budget=PAIR_BUDGET, record=False)
            pairs[a][b] = d.steps if d.delivered else None
            delivered_pairs += d.delivered
    pair_steps = [s for row in pairs.values() for s in row.values() if s is not None]

    random_steps: list[int] = []
    failed: list[int] = []
    for seed in range(args.random):
        pose, a, b = random_task(world, seed)
        sim = Simulator(world, seed=seed, start=pose)
        d = deliver(sim, a, b, budget=RANDOM_BUDGET, record=False)
        if d.delivered:
            random_steps.append(d.steps)
        else:
            failed.append(seed)
    elapsed = time.perf_counter() - started

    print(f"steps per delivery from the corridor (seed {args.seed}); rows from, columns to")
    print("from \\ to | " + " | ".join(rooms))
    for a in rooms:
        cells = ["—" if a == b else str(pairs[a][b] or "failed") for b in rooms]
        print(f"{a} | " + " | ".join(cells))
    print(
        f"pairs delivered {delivered_pairs}/12, mean {sum(pair_steps) / len(pair_steps):.0f}, "
        f"min {min(pair_steps)}, max {max(pair_steps)}"
    )
    if random_steps:
        print(
            f"random starts delivered {len(random_steps)}/{args.random}, steps min "
            f"{min(random_steps)} mean {sum(random_steps) / len(random_steps):.0f} "
            f"max {max(random_steps)}; failed seeds {failed}"
        )
    summary = {
        "seed": args.seed,
        "pairs": pairs,
        "pairs_delivered": delivered_pairs,
        "pair_mean_steps": sum(pair_steps) / len(pair_steps) if pair_steps else None,
        "pair_max_steps": max(pair_steps) if pair_steps else None,
        "random_delivered": len(random_steps),
        "random_total": args.random,
        "random_failed_seeds": failed,
        "random_min_steps": min(random_steps) if random_steps else None,
        "random_mean_steps": sum(random_steps) / len(random_steps) if random_steps else None,
        "random_max_steps": max(random_steps) if random_steps else None,
        "seconds": round(elapsed, 1),
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
