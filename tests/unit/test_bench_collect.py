"""``make bench`` gathers every bench's last JSON line into one document."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def collect_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_collect", ROOT / "bench" / "collect.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_bench_has_quick_arguments() -> None:
    collect = collect_module()
    names = collect.benches()
    assert {"planner", "simulator", "fleet_sim", "driving", "worker"} <= set(names)
    assert "bare_echo" not in names and "collect" not in names
    assert set(collect.QUICK) == set(names)


def test_only_a_final_json_object_counts_as_figures() -> None:
    collect = collect_module()
    assert collect.last_json_line('table\n{"bench": "x", "ratio": 2.5}\n\n') == {
        "bench": "x",
        "ratio": 2.5,
    }
    assert collect.last_json_line('{"bench": "x"}\nratio 2.5\n') is None
    assert collect.last_json_line("[1, 2]\n") is None
    assert collect.last_json_line("") is None


def test_collect_prints_one_document_with_each_benchs_figures() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "collect.py"), "--only", "planner"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1  # progress goes to stderr
    document = json.loads(lines[0])
    assert document["quick"] is True
    planner = document["benches"]["planner"]
    assert planner["bench"] == "planner" and planner["tasks"] == 10_000
    assert planner["loop_ms"] > planner["vectorised_ms"] > 0
