"""Benchmark: the full simulator step against bare physics with IR and a fixed pymunk reference.

Run: ``.venv/bin/python bench/simulator.py [--steps N] [--rounds R]``

Three variants run in alternating rounds of the same run, so their ratios are not
skewed by machine load (the best round of each is reported):

* **full** — ``Simulator.step``: physics (16 sub-steps) + 8 IR + 8 light + camera
  image + OpenCV vision + room tracker, an open-loop wheel script from the corridor
  start that scrapes walls and turns;
* **baseline** — physics + the 8 IR readings only (``advance`` + ``read_ir``);
* **reference** — a fixed yardstick that does not change with our code: a bare pymunk
  body among the office's walls, its velocity set, one ``space.step`` of 64 ms and
  eight ``segment_query_first`` calls a step.

``--profile`` prints instead a cProfile table of the full step (where its time goes).

Prints steps per second, the cost ratios and the real-time factor (steps per second ×
the 64 ms step); the last line of stdout is JSON with ``full_steps_per_s``,
``baseline_steps_per_s``, ``reference_steps_per_s``, ``full_over_reference`` (cost
ratio) and ``real_time_factor`` (of the full step).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import time

import pymunk

from app.core.percept import MotorCommand
from app.robot import Simulator, World, load_world


def _script(n: int) -> list[MotorCommand]:
    pattern = [(1.0, 1.0), (1.0, 0.6), (-0.4, 0.9), (1.0, 0.95), (0.7, -0.7), (1.0, 1.0)]
    return [MotorCommand(*pattern[(i // 23) % len(pattern)]) for i in range(n)]


def _reference_round(world: World, script: list[MotorCommand]) -> float:
    """Seconds for the fixed reference: bare body, one 64 ms step, eight segment queries."""
    space = pymunk.Space()
    for wall in world.walls:
        space.add(pymunk.Segment(space.static_body, wall.a, wall.b, 2.0))
    body = pymunk.Body(80.0, pymunk.moment_for_circle(80.0, 0.0, 35.0))
    start = world.start("corridor")
    body.position = (start.x, start.y)
    body.angle = start.heading
    space.add(body, pymunk.Circle(body, 35.0))
    everything = pymunk.ShapeFilter()
    t0 = time.perf_counter()
    for command in script:
        a = body.angle
        v = 50.0 * (command.left + command.right)
        body.velocity = (v * math.cos(a), v * math.sin(a))
        body.angular_velocity = (command.right - command.left) * 100.0 / 53.0
        space.step(0.064)
        x, y = body.position
        for k in range(8):
            ray = a + k * math.pi / 4.0
            end = (x + 95.0 * math.cos(ray), y + 95.0 * math.sin(ray))
            space.segment_query_first((x, y), end, 0.0, everything)
    return time.perf_counter() - t0


def _profile(world: World, script: list[MotorCommand]) -> None:
    """Print the functions the full step spends its time in (cProfile, own time first)."""
    sim = Simulator(world, seed=1, start="corridor")
    profiler = cProfile.Profile()
    profiler.enable()
    for command in script:
        sim.step(command)
    profiler.disable()
    out = io.StringIO()
    stats = pstats.Stats(profiler, stream=out)
    stats.sort_stats("tottime").print_stats(15)
    print(f"cProfile of {len(script)} full steps (own time first):")
    print(out.getvalue())
    total = sum(row[2] for row in stats.stats.values())  # type: ignore[attr-defined]
    print(json.dumps({"bench": "simulator_profile", "steps": len(script), "seconds": total}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--profile", action="store_true", help="a cProfile table instead")
    args = parser.parse_args()
    world = load_world()
    script = _script(args.steps)
    Simulator(world).step(MotorCommand.stop())  # compiled kernels loaded before any clock
    if args.profile:
        _profile(world, _script(args.steps * args.rounds))
        return
    times: dict[str, list[float]] = {"full": [], "baseline": [], "reference": []}
    for _ in range(args.rounds):
        sim = Simulator(world, seed=1, start="corridor")
        t0 = time.perf_counter()
        for command in script:
            sim.advance(command)
            sim.read_ir()
        times["baseline"].append(time.perf_counter() - t0)
        sim = Simulator(world, seed=1, start="corridor")
        t0 = time.perf_counter()
        for command in script:
            sim.step(command)
        times["full"].append(time.perf_counter() - t0)
        times["reference"].append(_reference_round(world, script))
    step_s = Simulator(world).config.step_seconds
    rate = {name: args.steps / min(values) for name, values in times.items()}
    load = os.getloadavg()[0]
    print(f"steps per round: {args.steps}, rounds: {args.rounds} (best round reported)")
    print(f"load average (1 min) at the end: {load:.2f}")
    print(
        f"reference (bare body, 1 step, 8 queries): {rate['reference']:8.0f} steps/s  "
        f"real-time x{rate['reference'] * step_s:.0f}"
    )
    print(
        f"baseline (physics + 8 IR):                {rate['baseline']:8.0f} steps/s  "
        f"real-time x{rate['baseline'] * step_s:.0f}"
    )
    print(
        f"full (+ light, camera, vision, tracker):  {rate['full']:8.0f} steps/s  "
        f"real-time x{rate['full'] * step_s:.0f}"
    )
    print(f"full / reference cost ratio:              {rate['reference'] / rate['full']:8.2f}")
    print(f"full / baseline cost ratio:               {rate['baseline'] / rate['full']:8.2f}")
    print(
        json.dumps(
            {
                "bench": "simulator",
                "steps": args.steps,
                "rounds": args.rounds,
                "full_steps_per_s": round(rate["full"], 1),
                "baseline_steps_per_s": round(rate["baseline"], 1),
                "reference_steps_per_s": round(rate["reference"], 1),
                "full_over_reference": round(rate["reference"] / rate["full"], 3),
                "full_over_baseline": round(rate["baseline"] / rate["full"], 3),
                "real_time_factor": round(rate["full"] * step_s, 1),
                "load_average_1min": round(load, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
