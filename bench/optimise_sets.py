"""Optimise mode against no adjustment and paper mode, on generated seven-task sets.

Each set: seven deliveries between distinct random room pairs (each pair at most once),
deadlines uniform in 3,000–12,500 steps, the robot starting in the corridor — generated
from ``--seed`` by :func:`app.experiments.generalise.generate_sets` (the sets of
``errand experiment generalise --seed``); each set is run at noise seed ``--noise`` with
``off`` (no adjustment, the baseline measured in the same run), ``paper`` (Eq 5) and
``optimise``.  ``--shared`` runs the shared seven tasks instead
(``app/experiments/tasks/seven_tasks.json``).  Prints a table and a progress line per
set, then one line of JSON (last stdout line).

    .venv/bin/python bench/optimise_sets.py [--sets 6] [--seed 101] [--noise 11]
    .venv/bin/python bench/optimise_sets.py --shared --noise 1
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
from typing import Any

from app.core.config import PlannerMode, PlannerSettings
from app.experiments.generalise import generate_sets
from app.experiments.limit import best_order, measure_travel
from app.experiments.runner import Scenario, load_scenario, run_scenario
from app.experiments.suite import SEVEN_FILE
from app.robot.world import load_world

MODES = (PlannerMode.OFF, PlannerMode.PAPER, PlannerMode.OPTIMISE)


def run(scenario: Scenario, noise: int, mode: PlannerMode, planner: PlannerSettings) -> Any:
    return asyncio.run(run_scenario(scenario, seed=noise, mode=mode, planner=planner))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sets", type=int, default=6)
    parser.add_argument("--seed", type=int, default=101)
    parser.add_argument("--noise", type=int, default=11)
    parser.add_argument("--shared", action="store_true")
    parser.add_argument("--margin", type=float, default=None, help="switch margin in steps")
    parser.add_argument("--modes", default="off,paper,optimise")
    parser.add_argument(
        "--limit", action="store_true", help="also the exhaustive-order limit on measured legs"
    )
    args = parser.parse_args()
    world = load_world()
    planner = PlannerSettings()
    if args.margin is not None:
        planner = planner.model_copy(update={"switch_margin_steps": args.margin})
    modes = [PlannerMode(m) for m in args.modes.split(",")]
    scenarios = (
        [load_scenario(SEVEN_FILE, world)]
        if args.shared
        else generate_sets(args.seed, args.sets, world.rooms)
    )
    table = measure_travel(world, args.noise) if args.limit else None
    rows: list[dict[str, Any]] = []
    for index, scenario in enumerate(scenarios):
        row: dict[str, Any] = {
            "tasks": [[t.from_room, t.to_room, t.deadline_steps] for t in scenario.tasks]
        }
        for mode in modes:
            result = run(scenario, args.noise, mode, planner)
            row[f"{mode.value}_steps"] = result.total_steps
            row[f"{mode.value}_met"] = result.deadlines_met
            row[f"{mode.value}_delivered"] = result.delivered
            done = sorted((t for t in result.tasks if t.done_step), key=lambda t: t.done_step)
            row[f"{mode.value}_order"] = [t.order for t in done]
        if table is not None:
            best, on_time, _ = best_order(scenario.tasks, table, "corridor")
            row["limit_steps"] = (on_time or best).steps
            for mode in modes:
                row[f"{mode.value}_over_limit"] = round(
                    row[f"{mode.value}_steps"] / row["limit_steps"], 3
                )
        if "off_steps" in row:
            for mode in modes:
                row[f"{mode.value}_gain_pct"] = round(
                    100.0 * (row["off_steps"] - row[f"{mode.value}_steps"]) / row["off_steps"], 2
                )
        rows.append(row)
        print(
            f"set {index + 1}/{len(scenarios)}: "
            + ", ".join(f"{m.value} {row[f'{m.value}_steps']}" for m in modes),
            file=sys.stderr,
            flush=True,
        )
    print(f"{'set':>4} " + " ".join(f"{m.value:>9} {'met':>3} {'gain%':>6}" for m in modes))
    for i, row in enumerate(rows, start=1):
        print(
            f"{i:>4} "
            + " ".join(
                f"{row[f'{m.value}_steps']:>9} {row[f'{m.value}_met']:>3} "
                f"{row.get(f'{m.value}_gain_pct', 0):>6}"
                for m in modes
            )
        )
    summary: dict[str, Any] = {"bench": "optimise_sets", "seed": args.seed, "noise": args.noise}
    summary["shared"] = args.shared
    summary["margin_steps"] = planner.switch_margin_steps
    for m in modes:
        if "off_steps" in rows[0]:
            gains = [r[f"{m.value}_gain_pct"] for r in rows]
            summary[f"{m.value}_mean_gain_pct"] = round(statistics.mean(gains), 2)
            summary[f"{m.value}_worst_gain_pct"] = min(gains)
        summary[f"{m.value}_met"] = sum(r[f"{m.value}_met"] for r in rows)
        if table is not None:
            ratios = [r[f"{m.value}_over_limit"] for r in rows]
            summary[f"{m.value}_median_over_limit"] = statistics.median(ratios)
            summary[f"{m.value}_max_over_limit"] = max(ratios)
    summary["sets"] = rows
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
