"""Run every benchmark and gather their figures into one JSON document (``make bench``).

Run: ``.venv/bin/python bench/collect.py [--full] [--only NAME ...]``

Each bench of this folder ends its output with one line of JSON; this runs them one
after the other (never in parallel: each measures its ratios against a baseline in the
same run, and a second bench beside it would skew both) and prints one JSON document,
``{"quick": …, "seconds": …, "benches": {name: figures}}``, as the last line of stdout.
Progress goes to stderr.  By default every bench runs with quick arguments, so the whole
set finishes in minutes; ``--full`` uses each bench's own defaults (the figures in
docs/PERFORMANCE.md).  A bench that fails, times out or ends without a JSON line is
listed with ``{"error": …}`` and the exit code is 1.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent

QUICK: dict[str, list[str]] = {
    "api_load": ["--clients", "16", "--seconds", "3"],
    "behaviour": ["--quick"],
    "chained_legs": ["--seeds", "2", "--rooms", "room3"],
    "dashboard": ["--rows", "50", "--repeat", "5"],
    "driving": ["--random", "5"],
    "fleet": ["--random", "4"],
    "fleet_sim": ["--steps", "300", "--rounds", "2"],
    "leg_gap": ["--sets", "1", "--estimates", "cold", "--singles", "0"],
    "optimise_sets": ["--sets", "1", "--modes", "off,optimise"],
    "planner": ["--repeat", "5"],
    "run_setup": ["--rounds", "3"],
    "sign_in_flood": ["--rounds", "1"],
    "simulator": ["--steps", "500", "--rounds", "2"],
    "worker": ["--rounds", "1"],
    "world": ["--ticks", "300", "--rounds", "1"],
}
"""Arguments that keep each bench to well under a minute on an idle 2-core machine."""

NOT_BENCHES = {"collect", "bare_echo"}
"""Scripts of this folder that are not benches (``bare_echo`` is api_load's baseline server)."""

TIMEOUT_S = 1800


def benches() -> list[str]:
    """Every bench script of this folder, by name, in alphabetical order."""
    return sorted(p.stem for p in BENCH.glob("*.py") if p.stem not in NOT_BENCHES)


def last_json_line(stdout: str) -> dict[str, Any] | None:
    """The figures a bench printed: its last non-empty line, if that is a JSON object."""
    lines = [line for line in stdout.splitlines() if line.strip()]
    if not lines:
        return None
    try:
        figures = json.loads(lines[-1])
    except json.JSONDecodeError:
        return None
    return figures if isinstance(figures, dict) else None


def run(name: str, *, full: bool) -> dict[str, Any]:
    """One bench's figures, or ``{"error": …}`` saying why there are none."""
    args = [] if full else QUICK.get(name, [])
    try:
        done = subprocess.run(
            [sys.executable, str(BENCH / f"{name}.py"), *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {TIMEOUT_S} s", "args": args}
    figures = last_json_line(done.stdout)
    if done.returncode != 0 or figures is None:
        why = f"exit code {done.returncode}" if done.returncode else "no JSON line at the end"
        tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
        return {"error": why, "args": args, "output_tail": tail}
    return figures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="each bench's own default arguments")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="run only these benches")
    args = parser.parse_args()
    names = benches()
    if args.only:
        unknown = sorted(set(args.only) - set(names))
        if unknown:
            parser.error(f"unknown bench(es): {', '.join(unknown)}; known: {', '.join(names)}")
        names = [n for n in names if n in args.only]
    started = time.perf_counter()
    results: dict[str, dict[str, Any]] = {}
    for name in names:
        t0 = time.perf_counter()
        print(f"== bench/{name}.py", file=sys.stderr, flush=True)
        results[name] = run(name, full=args.full)
        status = "error: " + results[name]["error"] if "error" in results[name] else "ok"
        print(f"   {status} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    document = {
        "quick": not args.full,
        "seconds": round(time.perf_counter() - started, 1),
        "benches": results,
    }
    print(json.dumps(document))
    return 1 if any("error" in figures for figures in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
