"""The paper's experiments (SPEC §5): single, seven, changing, random, and all of them.

Each experiment runs the real planner, queue, worker and simulator at speed 0
(:func:`~app.experiments.runner.run_scenario`), except the reactive baseline of
*changing*, which by definition has no planner (:mod:`app.experiments.reactive`).  Each
writes ``results.json``, ``report.md`` and PNG figures into its folder and returns the
results.

The runs of an experiment are independent of each other and go to a
:class:`~app.experiments.pool.Runs` (in this process, or a pool of processes with the
same results); ``all`` runs its four experiments side by side when there is a pool.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.core.config import PlannerMode
from app.experiments import figures
from app.experiments.generalise import generalise
from app.experiments.limit import best_order, limit_beaten
from app.experiments.pool import Runs
from app.experiments.runner import (
    DoorEvent,
    Estimates,
    RunResult,
    Scenario,
    TaskSpec,
    load_scenario,
)
from app.robot.driver import random_task
from app.robot.sim import Simulator
from app.robot.world import World, load_world

TASKS_DIR = Path(__file__).resolve().parent / "tasks"
SEVEN_FILE = TASKS_DIR / "seven_tasks.json"
"""The seven-task set (a copy of the shared stand-in for the paper's Table 2)."""
OTHER_SETS = ("chain_scrambled", "no_chain", "tight_deadlines", "mixed_six")
"""The further task sets of *seven* (``tasks/<name>.json``)."""

PAPER = {
    "seven": {"without": 3956, "with": 3264, "reduction_pct": 17.4},
    "random": {"delivered": 30, "total": 30},
}


def _write(out: Path, results: dict[str, Any], report: str) -> dict[str, Any]:
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    (out / "report.md").write_text(report, encoding="utf-8")
    return results


def _result(future: Future[tuple[RunResult, Any]]) -> RunResult:
    return future.result()[0]


def _acting_modules(result: RunResult) -> list[str]:
    """The sequence of modules that acted, consecutive repeats collapsed."""
    seq: list[str] = []
    for _, module, _ in result.stats.modules:
        if not seq or seq[-1] != module:
            seq.append(module)
    return seq


# ------------------------------------------------------------------------------ single


def single(
    out: Path, *, seed: int = 1, world: World | None = None, runs: Runs | None = None
) -> dict[str, Any]:
    """Figs 9–10: room2→room1 and room4→room3 from the corridor."""
    world = world or load_world()
    runs = runs or Runs(1)
    pairs = (("room2", "room1"), ("room4", "room3"))
    futures = [
        runs.scenario(Scenario("corridor", (TaskSpec(1, src, dst, 5000),)), seed, world=world)
        for src, dst in pairs
    ]
    entries: list[dict[str, Any]] = []
    lines = [
        "# Single deliveries (Figs 9–10)\n",
        "| from | to | steps | delivered | module changes |",
        "|---|---|---|---|---|",
    ]
    for (src, dst), future in zip(pairs, futures, strict=True):
        result = _result(future)
        name = f"{src}_{dst}"
        figures.trajectory_png(result, out / f"trajectory_{name}.png")
        figures.timeline_png(
            result, out / f"timeline_{name}.png", title=f"{src} → {dst}: modules and behaviours"
        )
        modules = _acting_modules(result)
        entries.append(
            {
                "from": src,
                "to": dst,
                "steps": result.total_steps,
                "delivered": result.delivered == 1,
                "modules": modules,
                "trajectory_png": f"trajectory_{name}.png",
                "timeline_png": f"timeline_{name}.png",
            }
        )
        lines.append(
            f"| {src} | {dst} | {result.total_steps} | {result.delivered == 1} | {len(modules)} |"
        )
    lines.append("")
    for r in entries:
        lines.append(f"- {r['from']}→{r['to']}: {' → '.join(r['modules'])}")
    return _write(out, {"seed": seed, "runs": entries}, "\n".join(lines) + "\n")


# ------------------------------------------------------------------------------ seven


def _side(result: RunResult) -> dict[str, Any]:
    return {
        "total_steps": result.total_steps,
        "deadlines_met": result.deadlines_met,
        "delivered": result.delivered,
        "switches": result.stats.switches,
        "order_done": [
            t.order for t in sorted(result.tasks, key=lambda t: t.done_step or math.inf)
        ],
        "tasks": [t.to_json() for t in result.tasks],
    }


def _reduction(without: int, with_: int) -> float:
    return round(100.0 * (without - with_) / without, 2)


def start_database(
    world: World, seed: int, estimates: Estimates | str, runs: Runs | None = None
) -> Path | None:
    """The database measured runs start on: warm's copy source, or None (a fresh one)."""
    return (runs or Runs(1)).start_database(world, seed, estimates)


def compare(
    scenario: Scenario,
    seed: int,
    world: World,
    start_from: Path | None = None,
    modes: Sequence[PlannerMode] = (PlannerMode.OFF, PlannerMode.OPTIMISE),
    runs: Runs | None = None,
) -> list[Future[tuple[RunResult, Any]]]:
    """The same scenario in each of ``modes`` (default: without and with adjustment)."""
    runs = runs or Runs(1)
    return [runs.scenario(scenario, seed, m, world=world, start_from=start_from) for m in modes]


def seven(
    out: Path,
    *,
    seed: int = 1,
    tasks: Path | None = None,
    world: World | None = None,
    others: Sequence[str] = OTHER_SETS,
    estimates: Estimates | str = Estimates.WARM,
    runs: Runs | None = None,
) -> dict[str, Any]:
    """Fig 11: the seven tasks without adjustment, with it (the default mode, optimise)
    and in paper mode (Eq 5), the limit, and other task sets."""
    world = world or load_world()
    runs = runs or Runs(1)
    path = tasks or SEVEN_FILE
    scenario = load_scenario(path, world)
    travel = runs.travel(world, seed)
    begin = runs.start_database(world, seed, estimates)
    modes = (PlannerMode.OFF, PlannerMode.OPTIMISE, PlannerMode.PAPER)
    mains = compare(scenario, seed, world, begin, modes, runs)
    scenarios = [load_scenario(TASKS_DIR / f"{name}.json", world) for name in others]
    pending = [compare(other, seed, world, begin, runs=runs) for other in scenarios]
    without, with_, paper = (_result(f) for f in mains)
    figures.locations_png(
        [("without adjustment", without), ("with adjustment", with_)],
        out / "locations.png",
        title="robot's location over steps (Fig. 11b)",
    )
    figures.trajectory_png(without, out / "trajectory_without.png")
    figures.trajectory_png(with_, out / "trajectory_with.png")
    figures.task_steps_png(without, with_, out / "task_steps.png")
    start = scenario.start if isinstance(scenario.start, str) else "corridor"
    table = travel.result()
    best, best_on_time, tried = best_order(scenario.tasks, table, start)
    limit = best_on_time or best
    real = [
        (r.total_steps, r.deadlines_met == len(scenario.tasks)) for r in (without, with_, paper)
    ]
    results: dict[str, Any] = {
        "seed": seed,
        "tasks_file": str(path),
        "estimates": Estimates(estimates).value,
        "without": _side(without),
        "with": _side(with_),
        "paper": _side(paper),
        "reduction_pct": _reduction(without.total_steps, with_.total_steps),
        "paper_reduction_pct": _reduction(without.total_steps, paper.total_steps),
        "limit_steps": limit.steps,
        "limit_beaten": limit_beaten(best, best_on_time, real),
        "limit": {
            "best": best.to_json(),
            "best_meeting_deadlines": best_on_time.to_json() if best_on_time else None,
            "orders_tried": tried,
            "ours_over_limit": round(with_.total_steps / limit.steps, 4),
            "paper_over_limit": round(paper.total_steps / limit.steps, 4),
            "travel_steps": table.to_json(),
        },
        "published": PAPER["seven"],
        "other_sets": [],
    }
    for name, other, pair in zip(others, scenarios, pending, strict=True):
        a, b = (_result(f) for f in pair)
        results["other_sets"].append(
            {
                "name": name,
                "description": other.description,
                "without": a.total_steps,
                "with": b.total_steps,
                "reduction_pct": _reduction(a.total_steps, b.total_steps),
                "delivered": [a.delivered, b.delivered, len(other.tasks)],
                "deadlines_met": [a.deadlines_met, b.deadlines_met],
            }
        )
    sets = results["other_sets"]
    results["other_sets_mean_reduction_pct"] = (
        round(sum(s["reduction_pct"] for s in sets) / len(sets), 2) if sets else None
    )
    return _write(out, results, _seven_report(results))


def _seven_report(r: dict[str, Any]) -> str:
    w, a, q = r["without"], r["with"], r["paper"]
    lines = [
        "# Seven tasks with and without sequence adjustment (Fig. 11)\n",
        f"Estimates: {r['estimates']}. With = the default planner mode (optimise); "
        "paper = Eq (5)'s rules as published.\n",
        "| | paper (published) | without (ours) | with (ours) | paper mode (ours) |",
        "|---|---|---|---|---|",
        f"| total steps | 3956 → 3264 | {w['total_steps']} | {a['total_steps']} | "
        f"{q['total_steps']} |",
        f"| reduction | 17.4% | | {r['reduction_pct']}% | {r['paper_reduction_pct']}% |",
        f"| delivered | 7 | {w['delivered']} | {a['delivered']} | {q['delivered']} |",
        f"| deadlines met | – | {w['deadlines_met']} | {a['deadlines_met']} | "
        f"{q['deadlines_met']} |",
        f"| order done | – | {w['order_done']} | {a['order_done']} | {q['order_done']} |",
        "",
        f"Limit (exhaustive search over {r['limit']['orders_tried']} orders, measured legs): "
        f"**{r['limit_steps']} steps**, order {r['limit']['best']['order']}; "
        f"ours/limit = {r['limit']['ours_over_limit']} "
        f"(paper mode {r['limit']['paper_over_limit']})"
        + (
            " — a real run beat it: the measured legs are not a bound here"
            if r["limit_beaten"]
            else ""
        )
        + ".\n",
        "| order | from | to | deadline | steps without | steps with |",
        "|---|---|---|---|---|---|",
    ]
    for t0, t1 in zip(w["tasks"], a["tasks"], strict=True):
        lines.append(
            f"| {t0['order']} | {t0['from']} | {t0['to']} | {t0['deadline_steps']} | "
            f"{t0['steps']} | {t1['steps']} |"
        )
    lines += [
        "",
        "## Other task sets\n",
        "| set | without | with | reduction | delivered (w/o, w, of) |",
        "|---|---|---|---|---|",
    ]
    for s in r["other_sets"]:
        lines.append(
            f"| {s['name']} | {s['without']} | {s['with']} | {s['reduction_pct']}% | "
            f"{s['delivered']} |"
        )
    lines.append(f"\nMean reduction over the other sets: {r['other_sets_mean_reduction_pct']}%\n")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ changing


STILL = 0.02
"""Mean |wheel fraction| below which a step counts as standing still."""


@dataclass
class DoorWatch:
    """Per-step speed, and how the robot behaved while ``room``'s door was closed."""

    world: World
    room: str
    speeds: list[float] = field(default_factory=list)
    closed_steps: int = 0
    closed_speed: float = 0.0
    still_steps: int = 0
    still_distance: float = 0.0
    collisions_closed: int = 0
    _energy: float = 0.0
    _collisions: int = 0

    def __call__(self, sim: Simulator, step: int) -> None:
        truth = sim.ground_truth()
        speed = (truth.energy - self._energy) / 2.0  # mean |wheel fraction| this step
        self._energy = truth.energy
        self.speeds.append(speed)
        if not sim.door_open(self.room):
            self.collisions_closed += truth.collisions - self._collisions
            self.closed_steps += 1
            self.closed_speed += speed
            if speed < STILL:
                door = next(d for d in self.world.doors if d.room == self.room)
                centre = ((door.a[0] + door.b[0]) / 2, (door.a[1] + door.b[1]) / 2)
                self.still_steps += 1
                self.still_distance += math.dist((truth.pose.x, truth.pose.y), centre)
        self._collisions = truth.collisions

    def summary(self) -> dict[str, Any]:
        closed, still = self.closed_steps, self.still_steps
        return {
            "steps_while_closed": closed,
            "mean_speed_while_closed": round(self.closed_speed / closed, 4) if closed else None,
            "still_steps_while_closed": still,
            "mean_door_distance_when_still_mm": (
                round(self.still_distance / still, 1) if still else None
            ),
        }


CHANGING = {
    "closed_door": {
        "description": "room1→room3 from inside room1; room1's door is closed for 600 steps",
        "start": "room1",
        "from": "room1",
        "to": "room3",
        "room": "room1",
        "opens_at": 600,
    },
    "door_opens": {
        "description": "room2→room4 from the corridor; room2's door opens after 500 steps",
        "start": "corridor",
        "from": "room2",
        "to": "room4",
        "room": "room2",
        "opens_at": 500,
    },
}


def changing(
    out: Path,
    *,
    seed: int = 1,
    world: World | None = None,
    opens_at: int | None = None,
    runs: Runs | None = None,
) -> dict[str, Any]:
    """Fig 12: reactive baseline against the hybrid system with a closed door."""
    world = world or load_world()
    runs = runs or Runs(1)
    results: dict[str, Any] = {"seed": seed}
    lines = [
        "# Changing environment (Fig. 12)\n",
        "| scenario | controller | steps | completed | futile attempts | energy | "
        "mean speed while closed | still steps while closed | distance to door when still |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    pending = []
    for spec in CHANGING.values():
        opens = opens_at or int(spec["opens_at"])  # type: ignore[call-overload]
        room = str(spec["room"])
        doors = (DoorEvent(0, room, False), DoorEvent(opens, room, True))
        scenario = Scenario(
            str(spec["start"]), (TaskSpec(1, str(spec["from"]), str(spec["to"]), 6000),), doors
        )
        reactive_run = runs.reactive(
            world,
            seed=seed,
            start=str(spec["start"]),
            from_room=str(spec["from"]),
            to_room=str(spec["to"]),
            doors=doors,
            observe=DoorWatch(world, room),
        )
        hybrid_run = runs.scenario(
            scenario, seed, world=world, observe=DoorWatch(world, room), step_limit=6000
        )
        pending.append((opens, reactive_run, hybrid_run))
    for (name, spec), (opens, reactive_run, hybrid_run) in zip(
        CHANGING.items(), pending, strict=True
    ):
        reactive, watch_r = reactive_run.result()
        hybrid, watch_h = hybrid_run.result()
        assert isinstance(watch_r, DoorWatch) and isinstance(watch_h, DoorWatch)
        truth = reactive.sim.ground_truth()
        entry: dict[str, Any] = {
            "description": spec["description"],
            "door_opens_at": opens,
            "reactive": {
                "steps": reactive.steps,
                "energy": round(truth.energy, 2),
                "futile_attempts": reactive.turn_backs + watch_r.collisions_closed,
                "turn_backs": reactive.turn_backs,
                "collisions_while_closed": watch_r.collisions_closed,
                "completed": reactive.completed,
                **watch_r.summary(),
            },
            "hybrid": {
                "steps": hybrid.total_steps,
                "energy": round(hybrid.energy, 2),
                "futile_attempts": watch_h.collisions_closed,
                "turn_backs": 0,
                "collisions_while_closed": watch_h.collisions_closed,
                "completed": hybrid.completed and hybrid.delivered == 1,
                **watch_h.summary(),
            },
        }
        results[name] = entry
        figures.map_png(reactive.sim, out / f"trajectory_{name}_reactive.png")
        figures.trajectory_png(hybrid, out / f"trajectory_{name}_hybrid.png")
        figures.speed_png(
            [("reactive", watch_r.speeds), ("hybrid", watch_h.speeds)],
            opens,
            out / f"speed_{name}.png",
            title=f"{spec['description']}: wheel speed over steps",
        )
        for who in ("reactive", "hybrid"):
            e = entry[who]
            lines.append(
                f"| {name} | {who} | {e['steps']} | {e['completed']} | {e['futile_attempts']} | "
                f"{e['energy']} | {e['mean_speed_while_closed']} | "
                f"{e['still_steps_while_closed']} | {e['mean_door_distance_when_still_mm']} mm |"
            )
    return _write(out, results, "\n".join(lines) + "\n")


# ------------------------------------------------------------------------------ random


def random_starts(
    out: Path,
    *,
    seed: int = 1,
    count: int = 30,
    world: World | None = None,
    runs: Runs | None = None,
) -> dict[str, Any]:
    """Table 3: ``count`` random deliveries from random start poses (seeded)."""
    world = world or load_world()
    pool = runs or Runs(1)
    base = (seed - 1) * count
    tasks = [random_task(world, base + i) for i in range(count)]
    futures = [
        pool.scenario(
            Scenario(pose, (TaskSpec(1, src, dst, 8000),)), seed, world=world, step_limit=8000
        )
        for pose, src, dst in tasks
    ]
    done: list[tuple[dict[str, Any], RunResult]] = []
    for i, ((pose, src, dst), future) in enumerate(zip(tasks, futures, strict=True)):
        result = _result(future)
        done.append(
            (
                {
                    "task_seed": base + i,
                    "start": {
                        "x": round(pose.x, 1),
                        "y": round(pose.y, 1),
                        "heading": round(pose.heading, 4),
                    },
                    "from": src,
                    "to": dst,
                    "steps": result.total_steps,
                    "delivered": result.delivered == 1,
                    "failure_reason": result.tasks[0].failure_reason,
                },
                result,
            )
        )
    ok = [(r, res) for r, res in done if r["delivered"]]
    steps = [r["steps"] for r, _ in ok]
    results: dict[str, Any] = {
        "seed": seed,
        "delivered": len(ok),
        "total": count,
        "min_steps": min(steps) if steps else None,
        "mean_steps": round(sum(steps) / len(steps), 1) if steps else None,
        "max_steps": max(steps) if steps else None,
        "runs": [r for r, _ in done],
        "paper": PAPER["random"],
    }
    if ok:
        fastest = min(ok, key=lambda p: p[0]["steps"])
        slowest = max(ok, key=lambda p: p[0]["steps"])
        figures.trajectory_png(fastest[1], out / "trajectory_fastest.png")
        figures.trajectory_png(slowest[1], out / "trajectory_slowest.png")
        results["fastest"] = fastest[0]["task_seed"]
        results["slowest"] = slowest[0]["task_seed"]
    lines = [
        "# Random deliveries from random starts (Table 3)\n",
        "| | delivered | min steps | mean steps | max steps |",
        "|---|---|---|---|---|",
        f"| ours | {results['delivered']}/{count} | {results['min_steps']} | "
        f"{results['mean_steps']} | {results['max_steps']} |",
        "",
        "| task seed | from | to | steps | delivered |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['task_seed']} | {r['from']} | {r['to']} | {r['steps']} | {r['delivered']} |"
        for r, _ in done
    ]
    return _write(out, results, "\n".join(lines) + "\n")


# ------------------------------------------------------------------------------ all

EXPERIMENTS: dict[str, Callable[..., dict[str, Any]]] = {
    "single": single,
    "seven": seven,
    "changing": changing,
    "random": random_starts,
}


def run_experiment(
    name: str,
    out: Path,
    *,
    seed: int = 1,
    tasks: Path | None = None,
    estimates: Estimates | str = Estimates.WARM,
    sets: int = 20,
    workers: int | None = None,
) -> dict[str, Any]:
    """Run experiment ``name`` (or ``all``: the paper's four, one sub-folder each) into ``out``.

    ``generalise`` (``sets`` generated task sets, :mod:`app.experiments.generalise`) is
    not part of ``all``.  ``workers``: processes for the runs (:mod:`app.experiments.pool`;
    1 runs them one after another in this process; the results are the same).
    """
    with Runs(workers) as runs:
        return _experiment(name, out, runs, seed=seed, tasks=tasks, estimates=estimates, sets=sets)


ALL_FIRST = ("seven", "random", "changing", "single")
"""The order ``all`` starts its experiments in side by side: the longest first."""


def _experiment(
    name: str,
    out: Path,
    runs: Runs,
    *,
    seed: int,
    tasks: Path | None,
    estimates: Estimates | str,
    sets: int,
) -> dict[str, Any]:
    world = load_world()
    if name == "all":

        def one(n: str) -> dict[str, Any]:
            result = _experiment(
                n, out / n, runs, seed=seed, tasks=tasks, estimates=estimates, sets=sets
            )
            print(f"experiment {n}: done", file=sys.stderr, flush=True)
            return result

        if not runs.parallel:
            return {n: one(n) for n in EXPERIMENTS}
        # Each experiment waits on its runs in a thread of this process, so that the
        # pool always has the runs of all four to work on.
        with ThreadPoolExecutor(len(ALL_FIRST), thread_name_prefix="experiment") as threads:
            started = {n: threads.submit(one, n) for n in ALL_FIRST}
            return {n: started[n].result() for n in EXPERIMENTS}
    if name == "seven":
        return seven(out, seed=seed, tasks=tasks, world=world, estimates=estimates, runs=runs)
    if name == "generalise":
        return generalise(out, sets=sets, seed=seed, estimates=estimates, world=world, runs=runs)
    return EXPERIMENTS[name](out, seed=seed, world=world, runs=runs)
