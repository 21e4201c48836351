"""The generalisation experiment's generator and summary, on hand-made numbers."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest

from app.core.config import PlannerMode
from app.experiments.generalise import DEADLINES, generate_sets, set_result, summarise
from app.experiments.limit import TravelTable

ROOMS = ("room1", "room2", "room3", "room4")


def test_sets_have_seven_distinct_pairs_deadlines_in_range_and_a_corridor_start() -> None:
    sets = generate_sets(5, 30, ROOMS)
    assert len(sets) == 30
    for scenario in sets:
        pairs = [(t.from_room, t.to_room) for t in scenario.tasks]
        assert len(pairs) == 7 and len(set(pairs)) == 7
        assert all(a != b and {a, b} <= set(ROOMS) for a, b in pairs)
        assert all(DEADLINES[0] <= t.deadline_steps <= DEADLINES[1] for t in scenario.tasks)
        assert [t.order for t in scenario.tasks] == list(range(1, 8))
        assert scenario.start == "corridor"
    deadlines = [t.deadline_steps for s in sets for t in s.tasks]
    # uniform over the range: both halves drawn, spread over most of it
    assert min(deadlines) < 4000 and max(deadlines) > 11500
    assert len({tuple(t for t in s.tasks) for s in sets}) == 30


def test_the_same_seed_gives_the_same_sets_and_another_seed_others() -> None:
    assert generate_sets(5, 4, ROOMS) == generate_sets(5, 4, ROOMS)
    assert generate_sets(5, 4, ROOMS)[:2] == generate_sets(5, 2, ROOMS)
    assert generate_sets(5, 4, ROOMS) != generate_sets(6, 4, ROOMS)
    with pytest.raises(ValueError):
        generate_sets(1, 1, ("room1", "room2"))  # only two pairs


def _entry(reduction: float, over: float, paper_reduction: float, paper_over: float) -> Any:
    return {
        "reduction_pct": reduction,
        "ours_over_limit": over,
        "paper_reduction_pct": paper_reduction,
        "paper_over_limit": paper_over,
        "deadlines_met_without": 7,
        "deadlines_met_optimise": 7 if reduction >= 0 else 6,
        "limit_beaten": over < 1.0,
    }


def test_summary_takes_mean_worst_median_and_max_for_both_modes() -> None:
    sets = [
        _entry(10.0, 1.02, 5.0, 1.10),
        _entry(-2.0, 1.20, 0.0, 1.20),
        _entry(4.0, 1.04, 4.0, 1.04),
        _entry(0.0, 0.99, -1.0, 1.11),
    ]
    s = summarise(sets)
    assert s["mean_reduction_pct"] == 3.0
    assert s["worst_reduction_pct"] == -2.0
    assert s["median_ours_over_limit"] == 1.03  # (1.02 + 1.04) / 2
    assert s["max_ours_over_limit"] == 1.20
    assert s["paper_mean_reduction_pct"] == 2.0
    assert s["paper_worst_reduction_pct"] == -1.0
    assert s["paper_median_over_limit"] == 1.105
    assert s["paper_max_over_limit"] == 1.20
    assert s["sets_with_fewer_deadlines_met"] == 1
    assert s["limit_beaten_sets"] == 1
    with pytest.raises(ValueError):
        summarise([])


def _run(steps: int, met: int) -> Any:
    return SimpleNamespace(total_steps=steps, deadlines_met=met, delivered=7)


def test_a_set_entry_compares_each_mode_with_no_adjustment_and_the_limit() -> None:
    scenario = generate_sets(2, 1, ROOMS)[0]
    legs = [(a, b) for a in ROOMS for b in ROOMS if a != b]
    # every trip costs the same: the limit is the order with the most chaining
    table = TravelTable(
        {**{(a, b): 100 for a, b in legs}, **{("corridor", r): 100 for r in ROOMS}},
        {leg: 400 for leg in legs},
        {leg: 400 for leg in legs},
    )
    runs = {
        PlannerMode.OFF: _run(4000, 7),
        PlannerMode.PAPER: _run(3800, 7),
        PlannerMode.OPTIMISE: _run(3600, 6),
    }
    e = set_result(scenario, runs, table)
    assert (e["without_steps"], e["paper_steps"], e["optimise_steps"]) == (4000, 3800, 3600)
    assert e["reduction_pct"] == 10.0 and e["paper_reduction_pct"] == 5.0
    assert e["ours_over_limit"] == round(3600 / e["limit_steps"], 4)
    assert e["paper_over_limit"] == round(3800 / e["limit_steps"], 4)
    assert 7 * 400 <= e["limit_steps"] <= 7 * 500
    assert (e["deadlines_met_without"], e["deadlines_met_optimise"]) == (7, 6)
    assert len(e["tasks"]) == 7 and e["tasks"][0]["order"] == 1
    assert not e["limit_beaten"]
