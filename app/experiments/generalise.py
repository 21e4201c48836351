"""Does sequence adjustment generalise?  Random seven-task sets the project never saw.

``errand experiment generalise --sets N --seed S``: N task sets generated from the seed
(:func:`generate_sets`: seven distinct random room pairs each, deadlines uniform in
3,000–12,500 steps, the robot starting in the corridor).  Each set runs without
adjustment (mode ``off``), in ``paper`` mode (Eq 5 as published) and in ``optimise``
mode (the default), through the real planner, queue, worker and simulator, all on the
simulator seed S and starting from the same database (warm or cold estimates).  Its
limit is the exhaustive-order search over legs measured once for the seed
(:func:`app.experiments.limit.cached_travel`).  :func:`summarise` reduces the sets to
the figures the issue asks for.  The runs go to a :class:`~app.experiments.pool.Runs`
(one after another, or in a pool of processes with the same results); a progress line
per set is printed when its three runs are done, in the sets' order.
"""

from __future__ import annotations

import json
import random
import statistics
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from app.core.config import PlannerMode
from app.experiments import figures
from app.experiments.limit import TravelTable, best_order, limit_beaten
from app.experiments.pool import Runs
from app.experiments.runner import Estimates, RunResult, Scenario, TaskSpec
from app.robot.world import World, load_world

SET_SIZE = 7
DEADLINES = (3000, 12500)
"""Deadlines are drawn uniformly from this range of steps (both ends included)."""
MODES = (PlannerMode.OFF, PlannerMode.PAPER, PlannerMode.OPTIMISE)


def generate_sets(
    seed: int, count: int, rooms: Sequence[str], size: int = SET_SIZE
) -> list[Scenario]:
    """``count`` task sets of ``size`` distinct (from, to) room pairs, from ``seed``.

    The same seed gives the same sets; set k does not depend on how many are asked for.
    """
    pairs = [(a, b) for a in rooms for b in rooms if a != b]
    if size > len(pairs):
        raise ValueError(f"{len(rooms)} rooms have only {len(pairs)} pairs, not {size}")
    rng = random.Random(seed)
    sets = []
    for k in range(count):
        chosen = rng.sample(pairs, size)
        tasks = tuple(
            TaskSpec(i + 1, a, b, rng.randint(*DEADLINES)) for i, (a, b) in enumerate(chosen)
        )
        sets.append(Scenario("corridor", tasks, description=f"set {k + 1} of seed {seed}"))
    return sets


def _pct(without: int, other: int) -> float:
    return round(100.0 * (without - other) / without, 2)


def set_result(
    scenario: Scenario, runs: Mapping[PlannerMode, RunResult], table: TravelTable
) -> dict[str, Any]:
    """One set's entry of ``results.json`` (reduction and ours: optimise mode)."""
    best, on_time, _ = best_order(scenario.tasks, table)
    limit = on_time or best
    off, paper, opt = runs[PlannerMode.OFF], runs[PlannerMode.PAPER], runs[PlannerMode.OPTIMISE]
    n = len(scenario.tasks)
    real = [(r.total_steps, r.deadlines_met == n) for r in (off, paper, opt)]
    return {
        "tasks": [
            {
                "order": t.order,
                "from": t.from_room,
                "to": t.to_room,
                "deadline_steps": t.deadline_steps,
            }
            for t in scenario.tasks
        ],
        "without_steps": off.total_steps,
        "paper_steps": paper.total_steps,
        "optimise_steps": opt.total_steps,
        "limit_steps": limit.steps,
        "limit_order": list(limit.order),
        "reduction_pct": _pct(off.total_steps, opt.total_steps),
        "ours_over_limit": round(opt.total_steps / limit.steps, 4),
        "paper_reduction_pct": _pct(off.total_steps, paper.total_steps),
        "paper_over_limit": round(paper.total_steps / limit.steps, 4),
        "deadlines_met_without": off.deadlines_met,
        "deadlines_met_optimise": opt.deadlines_met,
        "deadlines_met_paper": paper.deadlines_met,
        "delivered": {m.value: runs[m].delivered for m in MODES},
        "limit_beaten": limit_beaten(best, on_time, real),
    }


def summarise(sets: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Mean and worst reduction, median and largest ours/limit; ``paper_``: paper mode's."""
    if not sets:
        raise ValueError("no sets to summarise")
    summary: dict[str, Any] = {}
    for prefix, reduction, over in (
        ("", "reduction_pct", "ours_over_limit"),
        ("paper_", "paper_reduction_pct", "paper_over_limit"),
    ):
        cuts = [float(s[reduction]) for s in sets]
        ratios = [float(s[over]) for s in sets]
        ours = "ours_" if not prefix else ""
        summary[f"{prefix}mean_reduction_pct"] = round(statistics.fmean(cuts), 2)
        summary[f"{prefix}worst_reduction_pct"] = min(cuts)
        summary[f"{prefix}median_{ours}over_limit"] = round(statistics.median(ratios), 4)
        summary[f"{prefix}max_{ours}over_limit"] = max(ratios)
    summary["sets_with_fewer_deadlines_met"] = sum(
        s["deadlines_met_optimise"] < s["deadlines_met_without"] for s in sets
    )
    summary["limit_beaten_sets"] = sum(bool(s["limit_beaten"]) for s in sets)
    return summary


def generalise(
    out: Path,
    *,
    sets: int = 20,
    seed: int = 1,
    estimates: Estimates | str = Estimates.WARM,
    world: World | None = None,
    progress: TextIO | None = None,
    runs: Runs | None = None,
) -> dict[str, Any]:
    """Run the experiment (module docstring) into ``out``; a line per set on ``progress``."""
    if sets < 1:
        raise ValueError("sets must be at least 1")
    world = world or load_world()
    stream = progress if progress is not None else sys.stderr
    scenarios = generate_sets(seed, sets, list(world.rooms))
    pool = runs or Runs(1)
    travel = pool.travel(world, seed)
    begin = pool.start_database(world, seed, estimates)
    pending = [
        {mode: pool.scenario(scenario, seed, mode, world=world, start_from=begin) for mode in MODES}
        for scenario in scenarios
    ]
    table = travel.result()
    entries = []
    for k, (scenario, futures) in enumerate(zip(scenarios, pending, strict=True)):
        done = {mode: future.result()[0] for mode, future in futures.items()}
        entry = set_result(scenario, done, table)
        entries.append(entry)
        print(
            f"set {k + 1}/{sets}: without {entry['without_steps']}, paper {entry['paper_steps']}, "
            f"optimise {entry['optimise_steps']}, limit {entry['limit_steps']}; "
            f"reduction {entry['reduction_pct']}% (paper {entry['paper_reduction_pct']}%), "
            f"ours/limit {entry['ours_over_limit']} (paper {entry['paper_over_limit']})",
            file=stream,
            flush=True,
        )
    results: dict[str, Any] = {
        "seed": seed,
        "estimates": Estimates(estimates).value,
        "set_size": SET_SIZE,
        "deadline_steps_range": list(DEADLINES),
        **summarise(entries),
        "sets": entries,
        "travel_steps": table.to_json(),
    }
    out.mkdir(parents=True, exist_ok=True)
    figures.over_limit_png(
        [e["ours_over_limit"] for e in entries],
        [e["paper_over_limit"] for e in entries],
        out / "over_limit.png",
    )
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    (out / "report.md").write_text(report(results), encoding="utf-8")
    return results


def report(r: Mapping[str, Any]) -> str:
    """``report.md``: the summary, the plot, and one row per set."""
    lines = [
        "# Sequence adjustment on generated task sets\n",
        f"{len(r['sets'])} sets of {r['set_size']} deliveries from seed {r['seed']} "
        f"(deadlines {r['deadline_steps_range'][0]}–{r['deadline_steps_range'][1]} steps, "
        f"corridor start), {r['estimates']} estimates.\n",
        "| mode | mean reduction | worst reduction | median ours/limit | max ours/limit |",
        "|---|---|---|---|---|",
        f"| optimise | {r['mean_reduction_pct']}% | {r['worst_reduction_pct']}% | "
        f"{r['median_ours_over_limit']} | {r['max_ours_over_limit']} |",
        f"| paper | {r['paper_mean_reduction_pct']}% | {r['paper_worst_reduction_pct']}% | "
        f"{r['paper_median_over_limit']} | {r['paper_max_over_limit']} |",
        "",
        f"Sets where optimise met fewer deadlines than no adjustment: "
        f"{r['sets_with_fewer_deadlines_met']}; sets where a real run beat the limit: "
        f"{r['limit_beaten_sets']}.\n",
        "![ours/limit per set](over_limit.png)\n",
        "| set | without | paper | optimise | limit | reduction (paper) | ours/limit (paper) "
        "| deadlines met w/o, opt |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, s in enumerate(r["sets"], start=1):
        lines.append(
            f"| {k} | {s['without_steps']} | {s['paper_steps']} | {s['optimise_steps']} | "
            f"{s['limit_steps']} | {s['reduction_pct']}% ({s['paper_reduction_pct']}%) | "
            f"{s['ours_over_limit']} ({s['paper_over_limit']}) | "
            f"{s['deadlines_met_without']}, {s['deadlines_met_optimise']} |"
        )
    return "\n".join(lines) + "\n"
