"""The experiments, small: real planner, queue, worker and simulator at speed 0."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

from app.accounts.passwords import PasswordHasher
from app.cli import main
from app.core.config import PlannerMode
from app.experiments.limit import (
    TravelTable,
    best_order,
    cached_travel,
    measure_travel,
    order_cost,
)
from app.experiments.runner import (
    Scenario,
    TaskSpec,
    run_scenario,
    template_database,
    warm_database,
)
from app.experiments.suite import changing
from app.robot.world import load_world

LONG_RUN_S = 900
"""Wall-clock bound for the slow experiments: 1–1.5 CPU minutes each, on shared cores."""

CHAIN = Scenario(
    "corridor",
    (
        TaskSpec(1, "room4", "room3", 2000),
        TaskSpec(2, "room1", "room2", 3000),
        TaskSpec(3, "room3", "room1", 6000),
    ),
)
"""Eq (3)–(4) take task 2 after task 1 (earlier deadline, older); but task 3 starts in
room3, where task 1 ends, and task 2 starts in room1, where task 3 ends."""


def test_single_experiment_writes_results_report_and_figures(tmp_path: Path) -> None:
    code = main(["experiment", "single", "--out", str(tmp_path)])
    assert code == 0
    results = json.loads((tmp_path / "results.json").read_text())
    runs = {(r["from"], r["to"]): r for r in results["runs"]}
    assert set(runs) == {("room2", "room1"), ("room4", "room3")}
    for run in runs.values():
        assert run["delivered"] and run["steps"] < 1000
        # Fig. 10: the modules that drove the robot, in order
        assert run["modules"][0] == "navigate"
        assert {"go_to_room", "find_object", "release_object"} <= set(run["modules"])
    for name in ("trajectory_room2_room1.png", "timeline_room4_room3.png", "report.md"):
        assert (tmp_path / name).stat().st_size > 1000


async def test_adjustment_chains_three_tasks_and_saves_the_empty_trips() -> None:
    without = await run_scenario(CHAIN, seed=1, mode=PlannerMode.OFF)
    with_ = await run_scenario(CHAIN, seed=1, mode=PlannerMode.OPTIMISE)
    assert without.delivered == with_.delivered == 3
    assert with_.deadlines_met == 3
    done = sorted(with_.tasks, key=lambda t: t.done_step or 0)
    assert [t.order for t in done] == [1, 3, 2]
    assert [t.order for t in sorted(without.tasks, key=lambda t: t.done_step or 0)] == [1, 2, 3]
    # two empty corridor trips (about 250 steps each) are saved
    assert with_.total_steps < 0.8 * without.total_steps


def test_hybrid_waits_at_the_closed_door_and_spends_less_than_reactive(tmp_path: Path) -> None:
    results = changing(tmp_path, opens_at=300, world=load_world())
    for name in ("closed_door", "door_opens"):
        reactive, hybrid = results[name]["reactive"], results[name]["hybrid"]
        assert reactive["completed"] and hybrid["completed"]
        assert hybrid["steps"] < reactive["steps"]
        assert hybrid["energy"] < reactive["energy"]
        assert reactive["futile_attempts"] >= 1 and hybrid["futile_attempts"] == 0
    # the hybrid robot stands still facing room1's black door for most of the 300 steps
    closed = results["closed_door"]["hybrid"]
    assert closed["still_steps_while_closed"] > 150
    assert closed["mean_speed_while_closed"] < 0.2
    assert results["closed_door"]["reactive"]["mean_speed_while_closed"] > 0.5
    saved = json.loads((tmp_path / "results.json").read_text())
    assert set(saved["door_opens"]["hybrid"]) >= {"steps", "energy", "futile_attempts", "completed"}


def test_exhaustive_search_finds_the_chain_with_hand_made_costs() -> None:
    rooms = ("room1", "room2", "room3", "room4")
    empty = {(a, b): 200 for a in (*rooms, "corridor") for b in rooms if a != b}
    loaded = {(a, b): 400 for a in rooms for b in rooms if a != b}
    chained = {(a, b): 350 for a in rooms for b in rooms if a != b}
    table = TravelTable(empty, loaded, chained)
    best, on_time, tried = best_order(CHAIN.tasks, table)
    assert tried == 6
    # 200 + 400 (room4→room3), 350 (room3→room1 chained), 350 (room1→room2 chained)
    assert best.order == (1, 3, 2) and best.steps == 1300
    assert on_time is not None and on_time.order == (1, 3, 2)
    # the queue order: 600, then 200 + 400 = 1200, then 200 + 400 = 1800
    assert order_cost(CHAIN.tasks, table).steps == 1800


@pytest.mark.slow
@pytest.mark.timeout(LONG_RUN_S)
def test_seven_tasks_adjustment_cuts_steps_near_the_limit(tmp_path: Path) -> None:
    code = main(["experiment", "seven", "--out", str(tmp_path)])
    assert code == 0
    r = json.loads((tmp_path / "results.json").read_text())
    assert r["without"]["delivered"] == r["with"]["delivered"] == 7
    assert r["with"]["deadlines_met"] >= r["without"]["deadlines_met"]
    assert r["reduction_pct"] >= 17.4  # the paper's figure
    assert r["estimates"] == "warm" and r["paper"]["delivered"] == 7
    assert r["paper_reduction_pct"] >= 17.4  # Eq (5) as published
    assert r["limit_beaten"] is False
    # The limit is a bound (legs measured from every release spot), within noise of ours.
    assert 0.99 <= r["limit"]["ours_over_limit"] < 1.05
    assert all(s["reduction_pct"] > -3.0 for s in r["other_sets"])


@pytest.mark.slow
@pytest.mark.timeout(LONG_RUN_S)
def test_more_noise_samples_only_lower_the_measured_legs() -> None:
    world = load_world()
    one = cached_travel(world, 3, samples=1)
    two = measure_travel(world, 3, samples=2)
    assert not one.failed and not two.failed
    pairs = [
        (one.empty, two.empty),
        (one.loaded, two.loaded),
        (one.chained, two.chained),
    ]
    lowered = 0
    for a, b in pairs:
        assert set(a) == set(b)
        for leg in a:
            assert b[leg] <= a[leg], leg  # the first sample of every leg is the same run
            lowered += b[leg] < a[leg]
    assert lowered >= 5  # a second noise stream finds cheaper runs of many legs
    assert cached_travel(world, 3, samples=1) is one  # measured once per seed


@pytest.mark.slow
@pytest.mark.timeout(LONG_RUN_S)
def test_generalise_runs_two_sets_in_three_modes_against_their_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["experiment", "generalise", "--sets", "2", "--seed", "3", "--out", str(tmp_path)])
    assert code == 0
    r = json.loads((tmp_path / "results.json").read_text())
    assert r["estimates"] == "warm" and r["seed"] == 3 and len(r["sets"]) == 2
    for s in r["sets"]:
        assert len(s["tasks"]) == 7 and len({(t["from"], t["to"]) for t in s["tasks"]}) == 7
        assert s["delivered"] == {"off": 7, "paper": 7, "optimise": 7}
        # the limit is a bound: no real run beat it, and every run is within reach of it
        assert not s["limit_beaten"]
        for steps in (s["without_steps"], s["paper_steps"], s["optimise_steps"]):
            assert s["limit_steps"] <= steps < 1.6 * s["limit_steps"]
        assert s["reduction_pct"] == round(
            100 * (s["without_steps"] - s["optimise_steps"]) / s["without_steps"], 2
        )
    assert r["worst_reduction_pct"] == min(s["reduction_pct"] for s in r["sets"])
    assert r["max_ours_over_limit"] == max(s["ours_over_limit"] for s in r["sets"])
    assert (tmp_path / "over_limit.png").stat().st_size > 5000
    assert "over_limit.png" in (tmp_path / "report.md").read_text()
    progress = [line for line in capsys.readouterr().err.splitlines() if line.startswith("set ")]
    assert [line.split(":")[0] for line in progress] == ["set 1/2", "set 2/2"]


async def test_a_warm_database_has_learned_travel_costs_and_nothing_open(tmp_path: Path) -> None:
    world = load_world()
    warm = await warm_database(world, 2, deliveries=3)
    assert await warm_database(world, 2, deliveries=3) == warm  # once per seed
    engine = create_engine(f"sqlite:///{warm}")
    with engine.connect() as conn:
        statuses = [r[0] for r in conn.execute(text("SELECT status FROM deliveries"))]
        samples = conn.execute(text("SELECT sum(samples), count(*) FROM travel_costs")).one()
        rooms = list(conn.execute(text("SELECT believed_room, true_room FROM robots")))
    engine.dispose()
    assert len(statuses) == 3 and set(statuses) <= {"done", "failed", "cancelled"}
    # three deliveries: at least six modules each, learned under their places
    assert samples[0] >= 18 and samples[1] >= 6
    assert rooms == [(None, None)]  # the robot is nowhere, as in a fresh database
    # a run on a copy starts with what was learned, and lists only its own tasks
    result = await run_scenario(
        Scenario("corridor", (TaskSpec(1, "room4", "room3", 3000),)), seed=2, start_from=warm
    )
    assert result.delivered == 1 and [t.order for t in result.tasks] == [1]
    engine = create_engine(f"sqlite:///{warm}")
    with engine.connect() as conn:
        assert conn.execute(text("SELECT count(*) FROM deliveries")).scalar() == 3  # unchanged
    engine.dispose()


@pytest.mark.parametrize(
    "argv",
    [
        ["experiment", "generalise", "--sets", "0"],
        ["experiment", "generalise", "--sets", "many"],
        ["experiment", "seven", "--estimates", "hot"],
        ["experiment", "single", "--workers", "0"],
    ],
)
def test_bad_experiment_arguments_are_usage_errors_that_name_the_option(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exited:
        main([*argv, "--out", str(tmp_path / "out")])
    assert exited.value.code == 2
    assert argv[2] in capsys.readouterr().err  # the option, with the reason
    assert not (tmp_path / "out").exists()  # nothing ran


async def test_runs_copy_the_template_and_hash_no_password_of_their_own(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    await template_database()  # made once per process, with its operator
    hashed: list[str] = []
    real = PasswordHasher.hash

    async def counting(self: PasswordHasher, password: str) -> str:
        hashed.append(password)
        return await real(self, password)

    monkeypatch.setattr(PasswordHasher, "hash", counting)
    scenario = Scenario("corridor", (TaskSpec(1, "room4", "room3", 3000),))
    first = await run_scenario(scenario, seed=5)
    second = await run_scenario(scenario, seed=5)
    assert hashed == []
    # each run had its own fresh database: the same task, the same ids, the same steps
    assert first.delivered == second.delivered == 1
    assert first.total_steps == second.total_steps
    assert first.tasks[0].delivery_id == second.tasks[0].delivery_id == 1
