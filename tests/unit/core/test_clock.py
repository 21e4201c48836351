from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from app.core.clock import ManualClock, WallClock


def test_manual_clock_moves_only_when_told() -> None:
    clock = ManualClock(datetime(2026, 3, 1, 8, 0, tzinfo=UTC))
    assert clock.now() == clock.now() == datetime(2026, 3, 1, 8, 0, tzinfo=UTC)
    assert clock.advance(0.064) == datetime(2026, 3, 1, 8, 0, tzinfo=UTC) + timedelta(
        milliseconds=64
    )
    with pytest.raises(ValueError):
        clock.advance(-1)
    with pytest.raises(ValueError):
        ManualClock(datetime(2026, 3, 1))  # naive


def test_wall_clock_is_aware_utc() -> None:
    assert WallClock().now().tzinfo is UTC
