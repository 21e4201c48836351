"""What it costs to give an experiment run its database and operator, before any step.

Each ``run_scenario`` needs an SQLite database at the schema's head and an operator who
submits its tasks.  Baseline (the way every run used to start): migrate a new file with
alembic and create the operator through the accounts service (argon2 hashes its
password).  Now: copy the process's template database (migrated and given the operator
once) and look the operator up.  Both build and close the same office on the result;
CPU seconds of this process (all threads), the same number of rounds, the same run.

    .venv/bin/python bench/run_setup.py [--rounds 10]

Prints a table, then one line of JSON (last stdout line).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import resource
import statistics
import tempfile
from pathlib import Path

from app.core.config import PlannerMode
from app.core.roles import Role
from app.db import migrate
from app.experiments import runner
from app.robot.world import load_world


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


async def _baseline(path: Path) -> None:
    url = f"sqlite+aiosqlite:///{path}"
    await asyncio.to_thread(migrate.upgrade, url)
    office = runner._office(url, load_world(), 1, PlannerMode.OFF, None)
    try:
        await office.accounts.create_user(runner.OPERATOR, runner.OPERATOR_PASSWORD, Role.OPERATOR)
    finally:
        await office.close()


async def _now(path: Path) -> None:
    runner.copy_database(await runner.template_database(), path)
    office = runner._office(f"sqlite+aiosqlite:///{path}", load_world(), 1, PlannerMode.OFF, None)
    try:
        await runner._operator(office)
    finally:
        await office.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args()
    load_world()
    with tempfile.TemporaryDirectory(prefix="errand-bench-") as tmp:
        # one of each first: imports, the template itself, alembic's caches
        asyncio.run(_baseline(Path(tmp) / "warm-base.db"))
        asyncio.run(_now(Path(tmp) / "warm-now.db"))
        times: dict[str, list[float]] = {"baseline": [], "now": []}
        for k in range(args.rounds):  # interleaved, so load changes hit both alike
            for name, setup in (("baseline", _baseline), ("now", _now)):
                started = _cpu_s()
                asyncio.run(setup(Path(tmp) / f"{name}-{k}.db"))
                times[name].append(_cpu_s() - started)
    base = statistics.median(times["baseline"]) * 1000
    now = statistics.median(times["now"]) * 1000
    print(f"{'setup':<42} {'CPU ms (median)':>16}")
    print(f"{'migrate + operator with argon2 (baseline)':<42} {base:>16.1f}")
    print(f"{'copy template + look operator up (now)':<42} {now:>16.1f}")
    print(f"baseline / now: {base / now:.1f}×")
    figures = {
        "rounds": args.rounds,
        "baseline_setup_cpu_ms": round(base, 1),
        "setup_cpu_ms": round(now, 1),
        "baseline_over_now": round(base / now, 2),
    }
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
