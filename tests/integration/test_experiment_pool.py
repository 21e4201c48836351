"""The runs of an experiment in a pool of processes: the same results, file for file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from app.cli import main
from app.experiments.pool import WORKERS_ENV, Runs, default_workers
from app.experiments.suite import changing, random_starts
from app.robot.world import load_world

LONG_RUN_S = 900


def test_random_starts_in_two_processes_write_the_serial_results(tmp_path: Path) -> None:
    world = load_world()
    with Runs(1) as serial:
        one = random_starts(tmp_path / "one", count=3, world=world, runs=serial)
    with Runs(2) as pool:
        assert pool.parallel
        two = random_starts(tmp_path / "two", count=3, world=world, runs=pool)
    assert one["delivered"] == 3  # the runs did something worth comparing
    assert two == one
    for name in ("results.json", "report.md"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()


@pytest.mark.slow
@pytest.mark.timeout(LONG_RUN_S)
def test_changing_in_two_processes_watches_the_doors_as_in_one(tmp_path: Path) -> None:
    # the door watchers run in the pool's processes and come back with what they saw
    world = load_world()
    with Runs(1) as serial:
        one = changing(tmp_path / "one", opens_at=300, world=world, runs=serial)
    with Runs(2) as pool:
        two = changing(tmp_path / "two", opens_at=300, world=world, runs=pool)
    assert one["closed_door"]["hybrid"]["still_steps_while_closed"] > 150
    assert one["closed_door"]["reactive"]["futile_attempts"] >= 1
    assert (tmp_path / "two" / "results.json").read_bytes() == (
        tmp_path / "one" / "results.json"
    ).read_bytes()
    assert two == one


def test_workers_come_from_the_environment_else_the_cpu_count(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(WORKERS_ENV, raising=False)
    assert default_workers() == max(1, os.cpu_count() or 1)
    monkeypatch.setenv(WORKERS_ENV, "3")
    assert default_workers() == 3
    assert Runs().workers == 3
    assert not Runs(1).parallel


@pytest.mark.parametrize("value", ["0", "two", "-1"])
def test_a_bad_workers_setting_is_a_usage_error_that_names_it(
    value: str,
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv(WORKERS_ENV, value)
    assert main(["experiment", "single", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert WORKERS_ENV in err and value in err
    assert not (tmp_path / "out").exists()  # nothing ran
