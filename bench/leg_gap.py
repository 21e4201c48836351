"""Where a run's steps go against its limit: every real leg beside the limit's leg.

Runs generated seven-task sets (``app.experiments.generalise.generate_sets``) in one
planner mode at one noise seed, each on its own SQLite file (a copy of the warm or cold
start), then reads the run's ``module_done`` events and splits every delivered task into
the legs the limit adds up (``app/experiments/limit.py``):

* *empty* ``place → f``: the pick-up's ``navigate`` + ``go_to_room(f)``;
* *loaded* ``f → t``: ``find_object`` + the drop-off (``navigate``, ``go_to_room(t)``,
  ``release_object``) after coming into ``f``;
* *chained* ``f → t``: the same when the pick-up's way in was skipped (the robot had
  just released a parcel in ``f``);

plus *waste*: modules of an attempt given up (a switch, a retry) and steps outside every
module.  Each kind's real steps are set beside the limit's legs (least of
``NOISE_SEEDS`` samples) and beside single-sample tables (one noise seed each), so the
gap splits into "the least of several samples" and "what the robot did".  Prints a
table, then one line of JSON (last stdout line).

    .venv/bin/python bench/leg_gap.py [--sets 5] [--seed 303] [--noise 13]
        [--mode optimise] [--estimates warm|cold] [--singles 3]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sqlite3
import statistics
import sys
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import Any

from app.core.config import PlannerMode
from app.experiments.generalise import generate_sets
from app.experiments.limit import (
    CORRIDOR,
    TravelTable,
    best_order,
    measure_travel,
    noise_seeds,
    order_cost,
)
from app.experiments.runner import (
    Scenario,
    copy_database,
    run_scenario,
    template_database,
    warm_database,
)
from app.robot.world import World, load_world

KINDS = ("empty", "loaded", "chained", "waste")


Events = list[tuple[int, str, dict[str, Any]]]


def _last_delivery(path: Path) -> int:
    """The highest delivery id in a database (the warm start's deliveries are not the run's)."""
    with sqlite3.connect(path) as db:
        (last,) = db.execute("SELECT coalesce(max(id), 0) FROM deliveries").fetchone()
    return int(last)


def _read(path: Path, after: int) -> tuple[Events, dict[int, tuple[str, str]]]:
    """The run's events in order and its deliveries' (from, to): ids above ``after``."""
    with sqlite3.connect(path) as db:
        rows = db.execute(
            "SELECT delivery_id, kind, data FROM delivery_events WHERE delivery_id > ? ORDER BY id",
            (after,),
        ).fetchall()
        pairs = db.execute(
            "SELECT id, from_room, to_room FROM deliveries WHERE id > ?", (after,)
        ).fetchall()
    events = [(int(d or 0), str(k), json.loads(data) if data else {}) for d, k, data in rows]
    return events, {int(i): (str(a), str(b)) for i, a, b in pairs}


def legs_of_run(
    events: Events, pairs: dict[int, tuple[str, str]], total_steps: int
) -> list[dict[str, Any]]:
    """The run's legs, each task's when it ends (see the module docstring).

    An empty leg starts where the robot was when the attempt's first module began: the
    room of the last ``go_to_room`` done by any task (the corridor at the start).
    """
    # Attempts: a delivery's module_done events since its last claim / switch-in / resume.
    attempt: dict[int, list[dict[str, Any]]] = defaultdict(list)
    origin: dict[int, str] = {}
    skipped: dict[int, bool] = defaultdict(bool)
    legs: list[dict[str, Any]] = []
    place = CORRIDOR
    counted = 0
    for delivery, kind, data in events:
        if kind in ("claimed", "switched_in", "resumed", "taken_over"):
            # (re)entered: a pick-up begun before starts over, its modules so far wasted
            wasted = sum(m["steps"] for m in attempt[delivery] if m["subtask"] == 0)
            if wasted:
                legs.append({"kind": "waste", "steps": wasted, "delivery": delivery})
                counted += wasted
            attempt[delivery] = [m for m in attempt[delivery] if m["subtask"] != 0]
            skipped[delivery] = False
        elif kind == "modules_skipped" and data.get("subtask") == 0:
            skipped[delivery] = True
        elif kind == "module_done":
            if data["subtask"] == 0 and not any(m["subtask"] == 0 for m in attempt[delivery]):
                origin[delivery] = place
            attempt[delivery].append(data)
            if data["module"] == "go_to_room":
                place = data["params"]["room"]
        elif kind == "done":
            mods = attempt.pop(delivery, [])
            pick = [m for m in mods if m["subtask"] == 0]
            drop = [m for m in mods if m["subtask"] == 1]
            go_in = [m for m in pick if m["module"] in ("navigate", "go_to_room")]
            find = [m for m in pick if m["module"] == "find_object"]
            f, t = pairs[delivery]
            if go_in and not skipped[delivery]:
                steps = sum(m["steps"] for m in go_in)
                a = origin.get(delivery, place)
                legs.append({"kind": "empty", "a": a, "b": f, "steps": steps})
                counted += steps
            kind_out = "chained" if skipped[delivery] else "loaded"
            steps = sum(m["steps"] for m in (*find, *drop))
            legs.append(
                {
                    "kind": kind_out,
                    "a": f,
                    "b": t,
                    "steps": steps,
                    "find": sum(m["steps"] for m in find),
                    "modules": [m["steps"] for m in (*find, *drop)],
                }
            )
            counted += steps
    legs.append({"kind": "waste", "steps": max(0, total_steps - counted), "outside": True})
    return legs


def limit_leg(table: TravelTable, leg: dict[str, Any]) -> int:
    kind = leg["kind"]
    key = (leg["a"], leg["b"])
    if kind == "empty":
        return table.empty[key]
    return table.loaded[key] if kind == "loaded" else table.chained[key]


async def _start(world: World, noise: int, estimates: str) -> Path:
    return await (warm_database(world, noise) if estimates == "warm" else template_database())


def run_set(
    scenario: Scenario, world: World, noise: int, mode: PlannerMode, start: Path
) -> tuple[int, list[dict[str, Any]], int]:
    with tempfile.TemporaryDirectory(prefix="errand-legs-") as tmp:
        path = Path(tmp) / "run.db"
        copy_database(start, path)
        after = _last_delivery(path)
        result = asyncio.run(
            run_scenario(
                scenario,
                seed=noise,
                mode=mode,
                world=world,
                database_url=f"sqlite+aiosqlite:///{path}",
            )
        )
        events, pairs = _read(path, after)
        legs = legs_of_run(events, pairs, result.total_steps)
        return result.total_steps, legs, result.delivered


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sets", type=int, default=5)
    parser.add_argument("--seed", type=int, default=303)
    parser.add_argument("--noise", type=int, default=13)
    parser.add_argument("--mode", default="optimise")
    parser.add_argument("--estimates", choices=("warm", "cold"), default="warm")
    parser.add_argument(
        "--singles", type=int, default=3, help="single-sample tables to price the legs with"
    )
    args = parser.parse_args()
    world = load_world()
    mode = PlannerMode(args.mode)
    table = measure_travel(world, args.noise)
    seeds = noise_seeds(args.noise)[: max(0, args.singles)]
    singles = [measure_travel(world, s, samples=1) for s in seeds]
    start = asyncio.run(_start(world, args.noise, args.estimates))
    real: dict[str, int] = defaultdict(int)
    least: dict[str, int] = defaultdict(int)
    single: dict[str, list[int]] = defaultdict(lambda: [0] * len(singles))
    find_steps: list[int] = []
    module_steps: dict[str, list[list[int]]] = defaultdict(list)
    per_leg: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    for k, scenario in enumerate(generate_sets(args.seed, args.sets, list(world.rooms))):
        total, legs, delivered = run_set(scenario, world, args.noise, mode, start)
        best, on_time, _ = best_order(scenario.tasks, table)
        limit = (on_time or best).steps
        by_order = {(t.from_room, t.to_room): t for t in scenario.tasks}
        done = [by_order[(g["a"], g["b"])] for g in legs if g["kind"] in ("loaded", "chained")]
        priced = order_cost(done, table).steps if len(done) == len(scenario.tasks) else None
        for g in legs:
            real[g["kind"]] += g["steps"]
            if g["kind"] == "waste":
                continue
            least[g["kind"]] += limit_leg(table, g)
            for i, s in enumerate(singles):
                single[g["kind"]][i] += limit_leg(s, g)
            if g["kind"] != "empty":
                find_steps.append(g["find"])
                module_steps[g["kind"]].append(g["modules"])
            per_leg.append({**g, "limit": limit_leg(table, g)})
        rows.append(
            {
                "set": k + 1,
                "steps": total,
                "delivered": delivered,
                "limit": limit,
                "order_priced": priced,
                "over_limit": round(total / limit, 4),
                "order_over_limit": None if priced is None else round(priced / limit, 4),
            }
        )
        print(
            f"set {k + 1}/{args.sets}: {total} steps, limit {limit}, its order priced {priced}",
            file=sys.stderr,
            flush=True,
        )
    head = f"{'kind':<8} {'real':>7} {'least of 3':>10} {'1 sample (each seed)':>24}"
    print(f"{head} {'real/least':>10}")
    summary: dict[str, Any] = {}
    for kind in KINDS:
        ratio = real[kind] / least[kind] if least.get(kind) else None
        singles_txt = ", ".join(str(v) for v in single[kind]) if kind != "waste" else "-"
        print(
            f"{kind:<8} {real[kind]:>7} {least.get(kind, 0):>10} {singles_txt:>24} "
            f"{'-' if ratio is None else f'{ratio:.4f}':>10}"
        )
        summary[kind] = {
            "real": real[kind],
            "least_of_3": least.get(kind, 0),
            "single_samples": single[kind] if kind != "waste" else None,
            "real_over_least": None if ratio is None else round(ratio, 4),
        }
    worst = sorted(per_leg, key=lambda g: g["limit"] - g["steps"])[:8]
    print("largest real-over-limit legs:")
    for g in worst:
        modules = g.get("modules")
        split = "" if modules is None else " (find, navigate, go_to_room, release: "
        split += "" if modules is None else ", ".join(str(m) for m in modules) + ")"
        print(f"  {g['kind']:<8} {g['a']}->{g['b']}: {g['steps']} vs {g['limit']}{split}")
    print(
        json.dumps(
            {
                "bench": "leg_gap",
                "seed": args.seed,
                "noise": args.noise,
                "mode": mode.value,
                "estimates": args.estimates,
                "kinds": summary,
                "module_means": {
                    kind: [round(statistics.mean(col), 1) for col in zip(*rows_, strict=True)]
                    for kind, rows_ in module_steps.items()
                },
                "find_object_mean_steps": round(statistics.mean(find_steps), 1)
                if find_steps
                else None,
                "median_over_limit": statistics.median([float(r["over_limit"]) for r in rows]),
                "median_order_over_limit": statistics.median(
                    [float(r["order_over_limit"]) for r in rows if r["order_over_limit"]] or [0.0]
                ),
                "sets": rows,
            }
        )
    )


if __name__ == "__main__":
    main()
