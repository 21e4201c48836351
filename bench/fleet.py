"""Benchmark: deliveries per simulated hour with 1, 2 and 4 robots sharing one office.

Run: ``.venv/bin/python bench/fleet.py [--seed S | --seeds 601-610] [--random N] [--repeat K]
[--no-doors] [--park] [--robots 1,2,4] [--workloads seven,random]``

Each run goes through the real planner (a temporary SQLite queue, Eq 3–5 on), one
RobotWorker per robot and one shared simulated office (robots see and avoid each
other).  Workloads: the seven tasks of ``experiments/seven_tasks.json`` and N seeded
random room pairs, all submitted at step 0.  "Simulated hour" = steps × 64 ms.  The
scaling is reported against the one-robot run of the same workload, in the same run.
For every run the JSON also counts ``stuck_reports`` (modules the robots reported
stuck to the planner; the target is 0) and gives the steps per delivered task
(``steps_per_delivery``: min / mean / max of each delivery's own steps, from the step
its robot took it on until it was done).  Several robots reserve doorways (one
robot at a time passes a doorway; see ``app/robot/doors.py``) unless ``--no-doors``.  With
``--seeds`` (a range ``A-B`` or a list ``A,B,C``) every seed is run in turn and the JSON also
has ``"seeds"`` (each seed's figures) and ``"summary"``: per robot count and workload, the
seeds delivering everything, the min / mean scaling and the stuck reports in all.  The last
line of stdout is JSON with the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import random
import time

from app.experiments.runner import (
    Scenario,
    TaskSpec,
    parse_scenario,
    run_fleet_scenario,
)
from app.experiments.suite import SEVEN_FILE
from app.robot import load_world


def random_workload(n: int, seed: int) -> Scenario:
    rng = random.Random(seed)
    rooms = ["room1", "room2", "room3", "room4"]
    tasks = []
    for i in range(n):
        a, b = rng.sample(rooms, 2)
        tasks.append(TaskSpec(i + 1, a, b, 20_000))
    return Scenario("corridor", tuple(tasks))


def parse_seeds(text: str) -> list[int]:
    """``"601-605"`` → 601..605; ``"1,5,9"`` → [1, 5, 9]."""
    if "-" in text:
        first, last = (int(part) for part in text.split("-", 1))
        return list(range(first, last + 1))
    return [int(part) for part in text.split(",")]


def summary(per_seed: dict[str, dict[str, dict[str, object]]]) -> dict[str, dict[str, object]]:
    """Per figure key (``random30_4`` …): seeds that delivered everything, scaling, stuck."""
    keys = sorted({k for figures in per_seed.values() for k in figures})
    out: dict[str, dict[str, object]] = {}
    for key in keys:
        rows = [figures[key] for figures in per_seed.values() if key in figures]
        scaling = [float(str(r["scaling_vs_1"])) for r in rows if r["scaling_vs_1"] is not None]
        out[key] = {
            "seeds": len(rows),
            "all_delivered": sum(1 for r in rows if r["delivered"] == r["total"]),
            "delivered": sum(int(str(r["delivered"])) for r in rows),
            "total": sum(int(str(r["total"])) for r in rows),
            "scaling_min": round(min(scaling), 3) if scaling else None,
            "scaling_mean": round(sum(scaling) / len(scaling), 3) if scaling else None,
            "stuck_reports": sum(int(str(r["stuck_reports"])) for r in rows),
        }
    return out


def run_seed(
    seed: int, args: argparse.Namespace, counts: list[int], chosen: set[str], seven: Scenario
) -> dict[str, dict[str, object]]:
    """Every chosen workload at ``seed`` with every robot count: a table row each, and the
    figures by ``<workload>_<robots>``."""
    workloads = {
        name: scenario
        for name, scenario in (
            ("seven", seven),
            (f"random{args.random}", random_workload(args.random, seed)),
        )
        if name.rstrip("0123456789") in chosen
    }
    figures: dict[str, dict[str, object]] = {}
    print(
        f"{'workload':<10} {'robots':>6} {'delivered':>9} {'steps':>6} {'per hour':>9} "
        f"{'scaling':>8} {'wall s':>7} {'stuck':>5} {'min':>5} {'mean':>7} {'max':>5}"
    )
    for name, scenario in workloads.items():
        base = None
        for robots in counts:
            t0 = time.perf_counter()
            result = asyncio.run(
                run_fleet_scenario(
                    scenario,
                    robots,
                    seed=seed,
                    door_reservations=None if args.doors else False,
                    park=args.park,
                )
            )
            wall = time.perf_counter() - t0
            rate = result.deliveries_per_hour
            if robots == 1:
                base = rate
            stuck = sum(st.stuck_reports for st in result.stats.values())
            per = [t.steps for t in result.tasks if t.delivered]
            figures[f"{name}_{robots}"] = {
                "robots": robots,
                "delivered": result.delivered,
                "total": len(result.tasks),
                "steps": result.total_steps,
                "deliveries_per_sim_hour": round(rate, 1),
                "scaling_vs_1": round(rate / base, 3) if base else None,
                "stuck_reports": stuck,
                "steps_per_delivery": {
                    "min": min(per, default=0),
                    "mean": round(sum(per) / len(per), 1) if per else 0.0,
                    "max": max(per, default=0),
                },
            }
            print(
                f"{name:<10} {robots:>6} {result.delivered:>4}/{len(result.tasks):<4} "
                f"{result.total_steps:>6} {rate:>9.1f} {(rate / base if base else 0.0):>7.2f}x "
                f"{wall:>7.1f} "
                f"{stuck:>5} {min(per, default=0):>5} {sum(per) / max(len(per), 1):>7.1f} "
                f"{max(per, default=0):>5}"
            )
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--seeds", default=None, help="several seeds, e.g. 601-610 or 1,5,9")
    parser.add_argument("--random", type=int, default=12, help="random deliveries")
    parser.add_argument(
        "--repeat",
        type=int,
        default=0,
        help="then run four robots on the seven tasks this many more times (runs with "
        "several robots are not repeatable step for step) and report each run's deliveries",
    )
    parser.add_argument(
        "--no-doors",
        dest="doors",
        action="store_false",
        help="several robots do not reserve doorways (they do by default)",
    )
    parser.add_argument(
        "--park",
        action="store_true",
        help="robots out of work park (WorkerConfig.park) before they stop (off by default)",
    )
    parser.add_argument("--robots", default="1,2,4", help="robot counts to run, e.g. 1,4")
    parser.add_argument("--workloads", default="seven,random", help="seven, random or both")
    args = parser.parse_args()
    counts = [int(n) for n in args.robots.split(",")]
    chosen = set(args.workloads.split(","))
    logging.disable(logging.INFO)
    world = load_world()
    seven = parse_scenario(json.loads(SEVEN_FILE.read_text()), world)
    per_seed: dict[str, dict[str, dict[str, object]]] = {}
    seeds = parse_seeds(args.seeds) if args.seeds else [args.seed]
    for seed in seeds:
        if len(seeds) > 1:
            print(f"seed {seed}")
        per_seed[str(seed)] = run_seed(seed, args, counts, chosen, seven)
    figures = per_seed[str(seeds[0])]
    repeats = [
        asyncio.run(
            run_fleet_scenario(
                seven,
                4,
                seed=seeds[0],
                door_reservations=None if args.doors else False,
                park=args.park,
            )
        ).delivered
        for _ in range(args.repeat)
    ]
    if repeats:
        print(f"seven tasks, 4 robots, {len(repeats)} more runs: delivered {repeats}")
    print(
        json.dumps(
            {
                "bench": "fleet",
                "seed": seeds[0],
                "doors": args.doors,
                "park": args.park,
                **figures,
                "seven_4_repeats_delivered": repeats,
                **({"seeds": per_seed, "summary": summary(per_seed)} if len(seeds) > 1 else {}),
            }
        )
    )


if __name__ == "__main__":
    main()
