"""Benchmark: the full simulator step against bare physics with the eight IR rays.

Run: ``.venv/bin/python bench/simulator.py [--steps N] [--rounds R]``

Both variants run the same open-loop wheel script from the same start, in
alternating rounds of the same run, so the ratio is not skewed by machine load.
The full step is physics + 8 IR + 8 light + camera image + OpenCV vision + room
tracker; the baseline is physics + 8 IR.  Prints steps per second, the ratio and
the real-time factor (steps per second × the 64 ms step).
"""

from __future__ import annotations

import argparse
import time

from app.core.percept import MotorCommand
from app.robot import Simulator, load_world


def _script(n: int) -> list[MotorCommand]:
    pattern = [(1.0, 1.0), (1.0, 0.6), (-0.4, 0.9), (1.0, 0.95), (0.7, -0.7), (1.0, 1.0)]
    return [MotorCommand(*pattern[(i // 23) % len(pattern)]) for i in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    world = load_world()
    script = _script(args.steps)
    full_times: list[float] = []
    base_times: list[float] = []
    for _ in range(args.rounds):
        sim = Simulator(world, seed=1, start="corridor")
        t0 = time.perf_counter()
        for command in script:
            sim.advance(command)
            sim.read_ir()
        base_times.append(time.perf_counter() - t0)
        sim = Simulator(world, seed=1, start="corridor")
        t0 = time.perf_counter()
        for command in script:
            sim.step(command)
        full_times.append(time.perf_counter() - t0)
    step_s = Simulator(world).config.step_seconds
    base = args.steps / min(base_times)
    full = args.steps / min(full_times)
    print(f"steps per round: {args.steps}, rounds: {args.rounds} (best round reported)")
    print(f"baseline (physics + 8 IR):        {base:8.0f} steps/s  real-time x{base * step_s:.0f}")
    print(f"full (+ light, camera, vision):   {full:8.0f} steps/s  real-time x{full * step_s:.0f}")
    print(f"full / baseline cost ratio:       {base / full:8.2f}  (target <= 4)")


if __name__ == "__main__":
    main()
