"""Benchmark: ticks per second of ``errand world`` with 1, 2 and 4 remote controllers.

Run: ``.venv/bin/python bench/world.py [--ticks N] [--rounds R]``

The world (a :class:`~app.world.server.WorldServer` at speed 0, in this process) serves
the office with N robots; each robot is driven by a controller **process** of its own
(this script with ``--controller``) over WebSocket on 127.0.0.1, sending an open-loop
wheel script (shifted per robot) as fast as the ticks come back.  The baseline is the
same robots in one process: the same :class:`~app.robot.fleet.Fleet` ticked directly
with the same scripts.  Both are timed over the same number of ticks, sizes and
baseline alternating in each round (best round reported), so the ratio is not skewed
by machine load.  The ratio ``remote / local`` is what running the office as its own
process costs per tick (one JSON round trip per controller, and the world waiting for
the slowest).  The last line of stdout is JSON with the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import sys
import time
from pathlib import Path

from app.core.percept import MotorCommand
from app.robot import load_world
from app.robot.fleet import Fleet

ROOT = Path(__file__).resolve().parents[1]

STARTS = ("corridor", "corridor_east", "room1", "room3")
SIZES = (1, 2, 4)
TOKEN = "bench-world-token-0001"
"""The world token of the bench's own world (it listens on 127.0.0.1 only)."""


def script(n: int, phase: int) -> list[MotorCommand]:
    pattern = [(1.0, 1.0), (1.0, 0.6), (-0.4, 0.9), (1.0, 0.95), (0.7, -0.7), (1.0, 1.0)]
    return [MotorCommand(*pattern[((i + phase) // 23) % len(pattern)]) for i in range(n)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def controller(url: str, robot: str, index: int) -> None:
    """One robot's controller: step its script round and round until the world goes."""
    from app.world.remote import RemoteBody

    body = RemoteBody(url, robot, load_world(), token=TOKEN, retry_s=0.05)
    await body.start()
    commands = script(1000, 37 * index)
    i = 0
    try:
        while True:
            await asyncio.wait_for(body.step_async(commands[i % len(commands)]), timeout=10)
            i += 1
    except TimeoutError:
        pass
    finally:
        await body.close()


async def remote_round(n: int, ticks: int) -> float:
    """Seconds the world takes for ``ticks`` ticks with ``n`` controller processes."""
    from app.world.server import WorldConfig, WorldServer

    ids = [f"r{k + 1}" for k in range(n)]
    fleet = Fleet(load_world(), seed=1, robots=dict(zip(ids, STARTS[:n], strict=True)))
    url = f"ws://127.0.0.1:{free_port()}"
    server = WorldServer(fleet, token=TOKEN, url=url, config=WorldConfig(tick_deadline_s=2.0))
    stop = asyncio.Event()
    task = asyncio.create_task(server.run(stop))
    await asyncio.wait_for(server.ready.wait(), timeout=30)
    procs = [
        await asyncio.create_subprocess_exec(
            sys.executable, __file__, "--controller", url, robot, str(k), cwd=ROOT
        )
        for k, robot in enumerate(ids)
    ]
    try:
        # every controller connected and driving before the clock starts
        for _ in range(600):  # bounded: 60 s
            engaged = list(server.controllers().values()).count("engaged")
            if engaged == n:
                break
            await asyncio.sleep(0.1)
        else:
            raise RuntimeError(f"only {engaged} of {n} controllers came up")
        start_ticks, t0 = server.ticks, time.perf_counter()
        # polling the counter costs the world nothing on its tick path
        while server.ticks < start_ticks + ticks:  # noqa: ASYNC110
            await asyncio.sleep(0.005)
        elapsed = time.perf_counter() - t0
        done = server.ticks - start_ticks
        if server.late:
            raise RuntimeError(f"controllers were late: {server.late}")
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=30)
        for p in procs:
            p.terminate()
        for p in procs:
            await asyncio.wait_for(p.wait(), timeout=30)
    return elapsed * ticks / done


def local_round(n: int, ticks: int) -> float:
    """Seconds the same robots take for ``ticks`` ticks in one process."""
    ids = [f"r{k + 1}" for k in range(n)]
    fleet = Fleet(load_world(), seed=1, robots=dict(zip(ids, STARTS[:n], strict=True)))
    scripts = [script(1000, 37 * k) for k in range(n)]
    t0 = time.perf_counter()
    for i in range(ticks):
        fleet.step({r: scripts[k][i % 1000] for k, r in enumerate(ids)})
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--controller", nargs=3, metavar=("URL", "ROBOT", "INDEX"))
    args = parser.parse_args()
    if args.controller:
        url, robot, index = args.controller
        asyncio.run(controller(url, robot, int(index)))
        return
    best: dict[str, float] = {}
    for _ in range(args.rounds):
        for n in SIZES:
            for kind, seconds in (
                ("local", local_round(n, args.ticks)),
                ("remote", asyncio.run(remote_round(n, args.ticks))),
            ):
                key = f"{kind}{n}"
                best[key] = min(best.get(key, float("inf")), seconds)
    load = os.getloadavg()[0]
    print(f"ticks per round: {args.ticks}, rounds: {args.rounds} (best round reported)")
    print(f"load average (1 min) at the end: {load:.2f}")
    figures: dict[str, dict[str, float]] = {}
    for n in SIZES:
        local = args.ticks / best[f"local{n}"]
        remote = args.ticks / best[f"remote{n}"]
        figures[str(n)] = {
            "local_ticks_per_s": round(local, 1),
            "remote_ticks_per_s": round(remote, 1),
            "remote_over_local": round(remote / local, 3),
        }
        print(
            f"{n} robot(s): one process {local:7.0f} ticks/s, world + {n} controller "
            f"process(es) {remote:7.0f} ticks/s, ratio {remote / local:.2f}"
        )
    print(
        json.dumps(
            {
                "bench": "world",
                "ticks": args.ticks,
                "rounds": args.rounds,
                "load": round(load, 2),
                "robots": figures,
            }
        )
    )


if __name__ == "__main__":
    main()
