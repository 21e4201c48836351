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
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import time
from typing import Any

from sqlalchemy import event
from sqlalchemy.engine import Engine

from app.core.percept import MotorCommand
from app.experiments.runner import run_scenario, tasks_from_pairs
from app.robot import Simulator, load_world
from app.robot.sim import StepResult
from app.robot.worker import RobotWorker, WorkerStats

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    logging.disable(logging.INFO)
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
