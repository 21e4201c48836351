"""The queue's invariants are checks that stay under ``python -O``: a named error, never
``assert``."""

from __future__ import annotations

import ast
from datetime import UTC, datetime
from pathlib import Path

import pytest

from app.scheduler.dispatch import assignment_of
from app.scheduler.errors import BrokenInvariant, DomainError
from app.scheduler.model import Delivery, DeliveryStatus, Order

ROOT = Path(__file__).resolve().parents[3]
PURE = ("app/scheduler", "app/core", "app/behaviour")
NOW = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def unplanned_delivery() -> Delivery:
    return Delivery(
        id=7,
        order=Order(
            user_id=1,
            command="deliver",
            from_room="room1",
            to_room="room2",
            deadline=NOW,
        ),
        note=None,
        created_at=NOW,
        status=DeliveryStatus.QUEUED,
        updated_at=NOW,
    )


def test_a_task_used_as_planned_without_a_plan_is_a_named_bug() -> None:
    d = unplanned_delivery()
    with pytest.raises(BrokenInvariant, match=r"delivery 7 .* has no plan"):
        d.current_call()
    with pytest.raises(BrokenInvariant):
        d.finish_subtask(NOW)
    with pytest.raises(BrokenInvariant):
        assignment_of(d, "test")
    # a bug is not a request the API refuses with a 4xx
    assert not issubclass(BrokenInvariant, DomainError)


def test_no_pure_module_checks_an_invariant_with_assert() -> None:
    found = [
        f"{path.relative_to(ROOT)}:{node.lineno}"
        for package in PURE
        for path in sorted((ROOT / package).rglob("*.py"))
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Assert)
    ]
    assert found == [], found
