"""Statistics of a time window: how punctual, how fast, how busy, between which rooms.

Pure: the figures are computed from plain records the caller reads (deliveries
submitted in the window, and each robot's status changes); ``since`` ≤ t < ``until``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timedelta

from app.scheduler.errors import ValidationFailed

MAX_WINDOW_DAYS = 366
WORKING = ("working",)
WAITING = ("waiting_at_door", "doorway_wait", "paused")
PARKED = ("parked", "starting")


@dataclass(frozen=True, slots=True)
class DeliveryRecord:
    """What statistics need of one delivery."""

    from_room: str | None
    to_room: str
    created_at: datetime
    deadline: datetime
    status: str
    finished_at: datetime | None
    late: bool


@dataclass(frozen=True, slots=True)
class StatusChange:
    """A robot is in ``status`` from ``at`` on (until its next change)."""

    robot_id: str
    status: str
    at: datetime


@dataclass(frozen=True, slots=True)
class RobotShare:
    """Shares (0–1) of the window a robot spent working, waiting and parked, over the
    part of the window its status is known (``known_s`` seconds)."""

    robot_id: str
    working: float
    waiting: float
    parked: float
    known_s: float


@dataclass(frozen=True, slots=True)
class Stats:
    """The figures of ``GET /api/stats`` (None where there is nothing to measure)."""

    since: datetime
    until: datetime
    submitted: int
    delivered: int
    failed: int
    cancelled: int
    on_time_rate: float | None
    median_delivery_s: float | None
    p90_delivery_s: float | None
    deliveries_per_hour: float
    robots: tuple[RobotShare, ...] = ()
    room_pairs: tuple[tuple[str, str, int], ...] = field(default=())
    """(from, to, count), most frequent first (``from`` is "" for a ``go``)."""


DEFAULT_WINDOW = timedelta(hours=24)
"""The window when only ``until`` (or nothing) is given: the day before it."""


def resolve_window(
    since: datetime | None, until: datetime | None, now: datetime
) -> tuple[datetime, datetime]:
    """``[since, until)`` with the defaults filled in (until: now; since: a day before),
    checked by :func:`check_window`; :class:`ValidationFailed` when a default would fall
    outside the calendar (an ``until`` in the first day of year 1)."""
    end = until or now
    if since is None:
        try:
            since = end - DEFAULT_WINDOW
        except OverflowError:
            raise ValidationFailed(
                "too early: the default window (the day before until) starts before year 1; "
                "give since",
                field="until",
            ) from None
    check_window(since, end)
    return since, end


def check_window(since: datetime, until: datetime) -> None:
    """:class:`ValidationFailed` naming the field when the window cannot be measured."""
    for name, at in (("since", since), ("until", until)):
        if at.tzinfo is None:
            raise ValidationFailed("must include a time zone", field=name)
    if until <= since:
        raise ValidationFailed("must be after since", field="until")
    if (until - since).days > MAX_WINDOW_DAYS:
        raise ValidationFailed(f"the window is at most {MAX_WINDOW_DAYS} days", field="since")


def quantile(sorted_values: Sequence[float], q: float) -> float:
    """The ``q`` quantile by linear interpolation between closest ranks (numpy's default)."""
    if not sorted_values:
        raise ValueError("no values")
    position = q * (len(sorted_values) - 1)
    low = int(position)
    high = min(low + 1, len(sorted_values) - 1)
    return sorted_values[low] + (sorted_values[high] - sorted_values[low]) * (position - low)


def robot_shares(
    changes: Sequence[StatusChange], since: datetime, until: datetime
) -> tuple[RobotShare, ...]:
    """Each robot's time shares in the window, from its status changes (those before
    ``since`` give the status at its start)."""
    by_robot: dict[str, list[StatusChange]] = {}
    for c in sorted(changes, key=lambda c: c.at):
        by_robot.setdefault(c.robot_id, []).append(c)
    shares = []
    for robot_id, robot_changes in sorted(by_robot.items()):
        spent: dict[str, float] = {}
        for change, following in zip(robot_changes, [*robot_changes[1:], None], strict=True):
            start = max(change.at, since)
            end = min(following.at if following else until, until)
            if end > start:
                spent[change.status] = spent.get(change.status, 0.0) + (end - start).total_seconds()
        known = sum(spent.values())
        if known <= 0:
            continue

        working, waiting, parked = (
            round(sum(spent.get(s, 0.0) for s in group) / known, 4)
            for group in (WORKING, WAITING, PARKED)
        )
        shares.append(RobotShare(robot_id, working, waiting, parked, known))
    return tuple(shares)


def compute(
    deliveries: Sequence[DeliveryRecord],
    changes: Sequence[StatusChange],
    since: datetime,
    until: datetime,
) -> Stats:
    """The window's figures; ``deliveries`` are those submitted in it."""
    done = [d for d in deliveries if d.status == "done" and d.finished_at is not None]
    durations = sorted(
        (d.finished_at - d.created_at).total_seconds() for d in done if d.finished_at
    )
    hours = (until - since).total_seconds() / 3600.0
    pairs = Counter((d.from_room or "", d.to_room) for d in deliveries)
    return Stats(
        since=since,
        until=until,
        submitted=len(deliveries),
        delivered=len(done),
        failed=sum(1 for d in deliveries if d.status == "failed"),
        cancelled=sum(1 for d in deliveries if d.status == "cancelled"),
        on_time_rate=round(sum(1 for d in done if not d.late) / len(done), 4) if done else None,
        median_delivery_s=round(quantile(durations, 0.5), 3) if durations else None,
        p90_delivery_s=round(quantile(durations, 0.9), 3) if durations else None,
        deliveries_per_hour=round(len(done) / hours, 4) if hours > 0 else 0.0,
        robots=robot_shares(changes, since, until),
        room_pairs=tuple(
            (a, b, n) for (a, b), n in sorted(pairs.items(), key=lambda kv: (-kv[1], kv[0]))
        ),
    )


__all__ = ["DeliveryRecord", "RobotShare", "Stats", "StatusChange", "check_window", "compute"]
