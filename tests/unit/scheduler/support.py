"""Helpers shared by the scheduler's unit and integration tests."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings
from app.core.roles import Role
from app.scheduler.model import Actor
from app.scheduler.ports import QueueStore
from app.scheduler.service import QueueService
from app.scheduler.views import Assignment, ModuleSucceeded

MIGRATION = Path(__file__).resolve().parents[3] / "migrations/versions/0001_initial_schema.py"

MEMBER_A = Actor(1, Role.MEMBER)
MEMBER_B = Actor(2, Role.MEMBER)
OPERATOR = Actor(3, Role.OPERATOR)
USERS = (MEMBER_A, MEMBER_B, OPERATOR)


def default_library() -> Mapping[str, Mapping[str, Any]]:
    """The library the migration seeds, read from the migration itself (one source)."""
    spec = importlib.util.spec_from_file_location("errand_migration_0001", MIGRATION)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    library: Mapping[str, Mapping[str, Any]] = module.DEFAULT_LIBRARY
    return library


def in_(clock: ManualClock, seconds: float) -> datetime:
    """A deadline ``seconds`` from the clock's now."""
    return clock.now() + timedelta(seconds=seconds)


def make_service(store: QueueStore, clock: ManualClock, **planner: Any) -> QueueService:
    """A service with the default planner (α=1, β=0.5, λ=0.3, f=+10/−2) unless overridden,
    in paper mode (Eq 5's rules, which most of the contract pins down) unless ``mode``."""
    planner.setdefault("mode", PlannerMode.PAPER)
    return QueueService(store, clock, PlannerSettings(**planner))


def succeeded(a: Assignment, *, steps: int, start: str | None, end: str | None) -> ModuleSucceeded:
    """The check event for finishing the assigned module."""
    return ModuleSucceeded(
        subtask_index=a.subtask_index,
        module_index=a.module_index,
        steps=steps,
        started_in=start,
        robot_room=end,
    )


def where_after(a: Assignment, room: str | None) -> str | None:
    """Where a module leaves the robot (for scripted robots in tests)."""
    if a.module == "go_to_room":
        return a.params["room"]
    if a.module == "navigate":
        return "corridor"
    return room
