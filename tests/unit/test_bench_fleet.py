"""``bench/fleet.py --seeds`` runs several seeds and sums them up per robot count."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def bench_fleet() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_fleet", ROOT / "bench" / "fleet.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _row(delivered: int, scaling: float | None, stuck: int) -> dict[str, object]:
    return {"delivered": delivered, "total": 30, "scaling_vs_1": scaling, "stuck_reports": stuck}


def test_seeds_are_a_range_or_a_list() -> None:
    fleet = bench_fleet()
    assert fleet.parse_seeds("601-605") == [601, 602, 603, 604, 605]
    assert fleet.parse_seeds("1,5,9") == [1, 5, 9]


def test_the_summary_counts_seeds_that_delivered_everything_and_every_stuck_report() -> None:
    fleet = bench_fleet()
    per_seed = {
        "601": {"random30_1": _row(30, 1.0, 0), "random30_4": _row(30, 2.6, 2)},
        "602": {"random30_1": _row(30, 1.0, 0), "random30_4": _row(29, 2.2, 3)},
    }
    got = fleet.summary(per_seed)["random30_4"]
    assert got == {
        "seeds": 2,
        "all_delivered": 1,
        "delivered": 59,
        "total": 60,
        "scaling_min": 2.2,
        "scaling_mean": 2.4,
        "stuck_reports": 5,
    }
