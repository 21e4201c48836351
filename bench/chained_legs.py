"""Chained legs by way in: leaving a room right after releasing a parcel there.

For every (way in W, room R, destination T) of the office (36 with four rooms) and each
simulator seed, the robot starts in the corridor and delivers W → R (the parcel is put
down wherever *release_object* stops, which depends on the way the robot came in), the
recipient takes it, and the robot does the chained task R → T as the planner runs it
(the pick-up's way in skipped: ``find_object``, ``navigate``, ``go_to_room(T)``,
``release_object``).  One line per run: the chained part's steps by module and where
the first parcel was released (ground truth, for the reader only).  Then, for each
(R, T), the mean steps after each way in, and one line of JSON (last line): the
chained steps in all, how far each run is over the same (R, T, seed)'s fewest (the
ratio worst / best way in is the spread this bench exists to show), and the runs more
than 50 steps over it.

    .venv/bin/python bench/chained_legs.py [--seeds 2 3 7] [--rooms room3 room4]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import dataclass

from app.core.modules import ModuleName
from app.experiments.limit import carry_calls
from app.robot import Simulator, load_world
from app.robot.driver import delivery_calls, run_sequence

BUDGET = 3000
"""Steps each of the two deliveries may take (twice a slow delivery from a random start)."""
SLOW_STEPS = 50
"""A run this many steps over its (room, to, seed)'s fewest counts as a slow way in."""


@dataclass(frozen=True, slots=True)
class ChainedRun:
    """One two-task run: W → R, then the chained R → T (steps of the chained part)."""

    seed: int
    way_in: str
    room: str
    to: str
    delivered: bool
    steps: int
    modules: dict[str, int]
    release_spot: tuple[int, int, float]


def run_chained(seed: int, way_in: str, room: str, to: str) -> ChainedRun:
    """Deliver ``way_in`` → ``room`` from the corridor, then ``room`` → ``to`` chained."""
    sim = Simulator(load_world(), seed=seed, start="corridor")
    parcel = sim.place_parcel(way_in)
    first = run_sequence(sim, delivery_calls(way_in, room), budget=BUDGET, record=False)
    pose = sim.ground_truth().pose
    spot = (round(pose.x), round(pose.y), round(pose.heading, 2))
    gripped = [r.held for r in first.runs if r.module == ModuleName.FIND_OBJECT and r.succeeded]
    sim.collect(gripped[0] if gripped and gripped[0] is not None else parcel)
    sim.place_parcel(room)
    second = run_sequence(sim, carry_calls(to), budget=BUDGET, record=False)
    return ChainedRun(
        seed=seed,
        way_in=way_in,
        room=room,
        to=to,
        delivered=first.succeeded and second.succeeded,
        steps=second.steps,
        modules={str(r.module): r.steps for r in second.runs},
        release_spot=spot,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[2, 3, 7])
    parser.add_argument("--rooms", nargs="*", default=None, help="only these rooms R")
    args = parser.parse_args(argv)
    rooms = list(load_world().room_colours())
    started = time.perf_counter()
    runs: list[ChainedRun] = []
    for room in args.rooms or rooms:
        others = [r for r in rooms if r != room]
        for to in others:
            for way_in in others:
                for seed in args.seeds:
                    run = run_chained(seed, way_in, room, to)
                    runs.append(run)
                    m = run.modules
                    print(
                        f"seed {seed} {way_in} > {room} > {to}: {run.steps} steps (find "
                        f"{m.get('find_object', 0)}, navigate {m.get('navigate', 0)}, go "
                        f"{m.get('go_to_room', 0)}, release {m.get('release_object', 0)}); "
                        f"released at {run.release_spot}; delivered {run.delivered}",
                        flush=True,
                    )
    over: list[int] = []
    ratios: list[float] = []
    print("\nmean chained steps by way in (room > to: way in = steps)")
    for room in args.rooms or rooms:
        for to in [r for r in rooms if r != room]:
            group = [r for r in runs if r.room == room and r.to == to]
            for seed in args.seeds:
                same = [r.steps for r in group if r.seed == seed]
                over.extend(s - min(same) for s in same)
                ratios.append(max(same) / min(same))
            means = {
                w: statistics.fmean(r.steps for r in group if r.way_in == w)
                for w in sorted({r.way_in for r in group})
            }
            print(f"  {room} > {to}: " + ", ".join(f"{w} = {s:.0f}" for w, s in means.items()))
    print(
        json.dumps(
            {
                "bench": "chained_legs",
                "seeds": args.seeds,
                "runs": len(runs),
                "not_delivered": sum(1 for r in runs if not r.delivered),
                "chained_steps": sum(r.steps for r in runs),
                "mean_over_fewest": round(statistics.fmean(over), 1),
                "max_over_fewest": max(over),
                "slow_way_in_runs": sum(1 for o in over if o > SLOW_STEPS),
                "worst_over_best_way_in": round(max(ratios), 3),
                "seconds": round(time.perf_counter() - started, 1),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
