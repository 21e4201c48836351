"""Benchmark: the whole robot loop (planner + modules + simulator + database) against the
simulator alone, in the same run.

Run: ``.venv/bin/python bench/worker.py [--rounds R]``

The loop runs a room2→room1 delivery through ``run_scenario`` (temporary SQLite, the
real QueueService, RobotWorker and behaviour modules, speed 0).  The baseline steps a
fresh simulator the same number of times with a fixed wheel command (full sensing:
IR, light, camera, vision, tracker).  A second baseline replays the loop's own wheel
commands on a fresh simulator (the same motion, so the same physics and sensing work,
without modules or database); the target compares against the first.  The best loop
round is also split into its simulator steps and the rest (modules, planner, database);
the loop's CPU time (best round; it moves far less with the machine's load than wall
time) and its SQL statements and transactions are counted too.  The last line of stdout
is JSON with the figures.

``--parts`` prints instead where the loop's CPU time goes: each part's process CPU time
(the simulator's steps, the behaviour networks, the queue's reports, claims and
heartbeats, the robot's row and snapshot saves, the worker's own bookkeeping), best
round of ``--rounds``, in microseconds per step of the delivery.
"""

from __future__ import annotations

import argparse
import asyncio
import functools
import inspect
import json
import logging
import os
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

from sqlalchemy import event
from sqlalchemy.engine import Engine

from app.core.percept import MotorCommand
from app.experiments.runner import run_scenario, tasks_from_pairs
from app.robot import Simulator, load_world
from app.robot.driver import ModuleSession
from app.robot.sim import StepResult
from app.robot.worker import RobotWorker, WorkerStats
from app.scheduler.service import QueueService

_commands: list[MotorCommand] = []
_in_simulator = [0.0]  # seconds the loop spent in Simulator.step this round
_loop = {"running": False, "cpu_s": 0.0, "statements": 0, "transactions": 0}
"""This round's robot loop (``RobotWorker.run``): CPU seconds of the process (all its
threads: the database driver's too), SQL statements and committed transactions."""
_step = Simulator.step
_run = RobotWorker.run


@event.listens_for(Engine, "before_cursor_execute")
def _statement(*_args: Any) -> None:
    if _loop["running"]:
        _loop["statements"] += 1


@event.listens_for(Engine, "commit")
def _commit(*_args: Any) -> None:
    if _loop["running"]:
        _loop["transactions"] += 1


async def _counted_run(
    self: RobotWorker, stop: asyncio.Event, *, until_idle: bool = False
) -> WorkerStats:
    _loop.update(running=True, statements=0, transactions=0)
    started = time.process_time()
    try:
        return await _run(self, stop, until_idle=until_idle)
    finally:
        _loop["cpu_s"] = time.process_time() - started
        _loop["running"] = False


def _recording_step(self: Simulator, command: MotorCommand) -> StepResult:
    _commands.append(command)
    started = time.perf_counter()
    try:
        return _step(self, command)
    finally:
        _in_simulator[0] += time.perf_counter() - started


_PARTS: list[tuple[type, str, str]] = [
    (Simulator, "step", "simulator step"),
    (ModuleSession, "decide", "behaviour networks (ModuleSession.decide)"),
    (ModuleSession, "__init__", "a module's new controller (ModuleSession)"),
    (QueueService, "report", "reports (QueueService.report, with the snapshot)"),
    (QueueService, "claim", "claims (QueueService.claim)"),
    (QueueService, "heartbeat", "lease renewals (QueueService.heartbeat)"),
    (RobotWorker, "_save", "robot row saves of their own"),
    (Simulator, "snapshot", "snapshots (Simulator.snapshot)"),
]


def _parts(rounds: int) -> None:
    """Each part's CPU time (own: a part inside another counts for itself only)."""
    spent: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    inner: list[float] = []

    def timed(label: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def account(started: float) -> None:
            took = time.process_time() - started
            nested = inner.pop()
            spent[label] += took - nested
            calls[label] += 1
            if inner:
                inner[-1] += took

        if inspect.iscoroutinefunction(f):

            @functools.wraps(f)
            async def coroutine(*args: Any, **kwargs: Any) -> Any:
                started = time.process_time()
                inner.append(0.0)
                try:
                    return await f(*args, **kwargs)
                finally:
                    account(started)

            return coroutine

        @functools.wraps(f)
        def function(*args: Any, **kwargs: Any) -> Any:
            started = time.process_time()
            inner.append(0.0)
            try:
                return f(*args, **kwargs)
            finally:
                account(started)

        return function

    for cls, name, label in _PARTS:
        setattr(cls, name, timed(label, getattr(cls, name)))
    best: tuple[float, dict[str, float], dict[str, int], int] | None = None
    for _ in range(rounds):
        spent.clear()
        calls.clear()
        RobotWorker.run = _counted_run  # type: ignore[method-assign]
        try:
            result = asyncio.run(run_scenario(tasks_from_pairs([("room2", "room1")]), seed=1))
        finally:
            RobotWorker.run = _run  # type: ignore[method-assign]
        if best is None or _loop["cpu_s"] < best[0]:
            best = (_loop["cpu_s"], dict(spent), dict(calls), result.total_steps)
    assert best is not None
    cpu, parts, counts, steps = best
    rest = cpu - sum(parts.values())
    print(f"delivery room2->room1: {steps} steps; loop CPU, best of {rounds} rounds, us/step")
    for label, seconds in sorted(parts.items(), key=lambda kv: -kv[1]):
        print(f"{label:52s} {counts[label]:5d} calls {seconds / steps * 1e6:7.1f}")
    rest_label = "the rest (worker, runner, event loop, driver thread)"
    print(f"{rest_label:52s} {'':11s} {rest / steps * 1e6:7.1f}")
    print(f"{'whole loop':52s} {'':11s} {cpu / steps * 1e6:7.1f}")
    print(
        json.dumps(
            {
                "bench": "worker_parts",
                "steps": steps,
                "loop_cpu_us_per_step": round(cpu / steps * 1e6, 1),
                "parts_us_per_step": {k: round(v / steps * 1e6, 1) for k, v in parts.items()},
                "rest_us_per_step": round(rest / steps * 1e6, 1),
                "load_average_1min": round(os.getloadavg()[0], 2),
            }
        )
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--parts", action="store_true", help="where the loop's CPU time goes")
    args = parser.parse_args()
    logging.disable(logging.INFO)
    if args.parts:
        _parts(args.rounds)
        return
    world = load_world()
    loop_rates: list[float] = []
    sim_rates: list[float] = []
    replay_rates: list[float] = []
    in_simulator: list[float] = []
    cpu: list[float] = []
    steps = 0
    for _ in range(args.rounds):
        _commands.clear()
        _in_simulator[0] = 0.0
        Simulator.step = _recording_step  # type: ignore[method-assign]
        RobotWorker.run = _counted_run  # type: ignore[method-assign]
        try:
            result = asyncio.run(run_scenario(tasks_from_pairs([("room2", "room1")]), seed=1))
        finally:
            Simulator.step = _step  # type: ignore[method-assign]
            RobotWorker.run = _run  # type: ignore[method-assign]
        steps = result.total_steps
        loop_rates.append(steps / result.wall_s)  # the robot loop only, not the set-up
        in_simulator.append(_in_simulator[0])
        cpu.append(_loop["cpu_s"])
        commands = list(_commands)

        sim = Simulator(world, seed=1, start="corridor")
        sim.place_parcel("room2")
        t0 = time.perf_counter()
        for command in commands:
            sim.step(command)
        replay_rates.append(len(commands) / (time.perf_counter() - t0))

        sim = Simulator(world, seed=1, start="corridor")
        command = MotorCommand(0.6, 0.55)
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step(command)
        sim_rates.append(steps / (time.perf_counter() - t0))
    loop, alone, replay = max(loop_rates), max(sim_rates), max(replay_rates)
    # The best loop round, split: its simulator steps and everything else (modules,
    # planner, database, bookkeeping), in microseconds per step.
    best = loop_rates.index(loop)
    loop_us = 1e6 / loop
    sim_us = in_simulator[best] / steps * 1e6
    realtime = loop * 0.064
    print(f"delivery room2->room1: {steps} steps, {args.rounds} rounds (best reported)")
    print(f"whole loop      : {loop:8.0f} steps/s  (x{realtime:.0f} real time)")
    print(f"simulator alone : {alone:8.0f} steps/s")
    print(f"simulator replaying the loop's commands: {replay:8.0f} steps/s")
    print(f"loop / simulator: {loop / alone:.2f}  (loop / replay: {loop / replay:.2f})")
    rest_us = loop_us - sim_us
    print(f"best loop round : {loop_us:.0f} us/step = simulator {sim_us:.0f} + rest {rest_us:.0f}")
    print(
        f"loop CPU        : {min(cpu) / steps * 1e6:.0f} us/step (best round, all threads); "
        f"{_loop['statements']} SQL statements in {_loop['transactions']} transactions"
    )
    print(
        json.dumps(
            {
                "bench": "worker",
                "steps": steps,
                "loop_steps_per_s": round(loop, 1),
                "simulator_steps_per_s": round(alone, 1),
                "ratio_loop_to_simulator": round(loop / alone, 3),
                "replay_steps_per_s": round(replay, 1),
                "ratio_loop_to_replay": round(loop / replay, 3),
                "loop_real_time_factor": round(realtime, 1),
                "loop_us_per_step": round(loop_us, 1),
                "loop_simulator_us_per_step": round(sim_us, 1),
                "loop_rest_us_per_step": round(rest_us, 1),
                "loop_cpu_us_per_step": round(min(cpu) / steps * 1e6, 1),
                "loop_sql_statements": _loop["statements"],
                "loop_transactions": _loop["transactions"],
                "load_average_1min": round(os.getloadavg()[0], 2),
            }
        )
    )


if __name__ == "__main__":
    main()
