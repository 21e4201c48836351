"""Benchmark: full simulator steps per second for fleets of 1, 2 and 4 robots in one office.

Run: ``.venv/bin/python bench/fleet_sim.py [--steps N] [--rounds R]``

Every robot runs the same open-loop wheel script (shifted per robot) from its own
start; one fleet tick steps every robot (physics once, then each robot's IR, light,
camera, vision and tracker).  Rounds of the sizes alternate in one run, so the
ratios are not skewed by machine load.  Prints ticks per second, robot-steps per
second and the cost of a tick against a one-robot fleet and the plain ``Simulator``;
the last line of stdout is JSON with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import time

from app.core.percept import MotorCommand
from app.robot import Simulator, load_world
from app.robot.fleet import Fleet

STARTS = ("corridor", "corridor_east", "room1", "room3")


def _script(n: int, phase: int) -> list[MotorCommand]:
    pattern = [(1.0, 1.0), (1.0, 0.6), (-0.4, 0.9), (1.0, 0.95), (0.7, -0.7), (1.0, 1.0)]
    return [MotorCommand(*pattern[((i + phase) // 23) % len(pattern)]) for i in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    world = load_world()
    sizes = (1, 2, 4)
    scripts = [_script(args.steps, 37 * k) for k in range(max(sizes))]
    best: dict[int | str, float] = {}
    for _ in range(args.rounds):
        sim = Simulator(world, seed=1, start="corridor")
        t0 = time.perf_counter()
        for command in scripts[0]:
            sim.step(command)
        best["sim"] = min(best.get("sim", float("inf")), time.perf_counter() - t0)
        for n in sizes:
            ids = [f"r{k + 1}" for k in range(n)]
            fleet = Fleet(world, seed=1, robots=dict(zip(ids, STARTS[:n], strict=True)))
            t0 = time.perf_counter()
            for i in range(args.steps):
                fleet.step({r: scripts[k][i] for k, r in enumerate(ids)})
            best[n] = min(best.get(n, float("inf")), time.perf_counter() - t0)
    load = os.getloadavg()[0]
    print(f"ticks per round: {args.steps}, rounds: {args.rounds} (best round reported)")
    print(f"load average (1 min) at the end: {load:.2f}")
    print(f"Simulator (1 robot):      {args.steps / best['sim']:7.0f} steps/s")
    fleets: dict[str, dict[str, float]] = {}
    for n in sizes:
        ticks = args.steps / best[n]
        print(
            f"Fleet of {n}:               {ticks:7.0f} ticks/s  {ticks * n:7.0f} robot-steps/s"
            f"  tick cost x{best[n] / best[1]:.2f} of one robot"
        )
        fleets[str(n)] = {
            "ticks_per_s": round(ticks, 1),
            "robot_steps_per_s": round(ticks * n, 1),
            "tick_cost_vs_one_robot": round(best[n] / best[1], 3),
            "tick_cost_vs_simulator": round(best[n] / best["sim"], 3),
        }
    print(
        json.dumps(
            {
                "bench": "fleet_sim",
                "steps": args.steps,
                "rounds": args.rounds,
                "simulator_steps_per_s": round(args.steps / best["sim"], 1),
                "fleets": fleets,
                "load_average_1min": round(load, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
