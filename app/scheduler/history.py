"""The history of deliveries: the filters a user narrows it by, checked before any query.

Pure: the filter is a value; the service hands it to ``QueueUnit.list_deliveries`` as
a :class:`~app.scheduler.ports.DeliveryQuery` and checks it against the world's rooms
first, so a bad filter is refused with its field (and reads nothing).
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from datetime import datetime

from app.core.limits import MAX_NOTE_LENGTH
from app.scheduler.errors import ValidationFailed
from app.scheduler.model import DeliveryStatus
from app.scheduler.ports import DeliveryQuery


@dataclass(frozen=True, slots=True)
class HistoryFilter:
    """What ``GET /api/deliveries`` narrows the list by (every field optional).

    ``since`` ≤ ``created_at`` < ``until`` (time-zone aware); ``q`` is text in the
    caller's *own* notes (case-insensitive; it narrows an operator's list to their own
    deliveries too, since notes are written for oneself); ``before`` is the cursor: only
    deliveries with a smaller id (the list is newest first, so the next page starts
    below the last id seen).
    """

    from_room: str | None = None
    to_room: str | None = None
    since: datetime | None = None
    until: datetime | None = None
    q: str | None = None
    before: int | None = None

    def check(self, rooms: Collection[str]) -> None:
        """Raise :class:`ValidationFailed` naming the first bad field."""
        valid = ", ".join(sorted(rooms))
        for name, room in (("from_room", self.from_room), ("to_room", self.to_room)):
            if room is not None and room not in rooms:
                raise ValidationFailed(f"unknown room {room!r}; valid: {valid}", field=name)
        for name, at in (("since", self.since), ("until", self.until)):
            if at is not None and at.tzinfo is None:
                raise ValidationFailed("must include a time zone", field=name)
        if self.since is not None and self.until is not None and self.until <= self.since:
            raise ValidationFailed("must be after since", field="until")
        if self.q is not None and not (1 <= len(self.q) <= MAX_NOTE_LENGTH):
            raise ValidationFailed(f"1 to {MAX_NOTE_LENGTH} characters", field="q")
        if self.before is not None and self.before < 1:
            raise ValidationFailed("must be a delivery id (1 or more)", field="cursor")

    def query(
        self,
        *,
        user_id: int | None,
        status: DeliveryStatus | None,
        limit: int,
        offset: int,
    ) -> DeliveryQuery:
        """The store's query for this filter (with whose, which status and what page)."""
        return DeliveryQuery(
            user_id=user_id,
            status=status,
            from_room=self.from_room,
            to_room=self.to_room,
            since=self.since,
            until=self.until,
            note_contains=self.q,
            before_id=self.before,
            limit=limit,
            offset=offset,
        )


def ascii_lower(text: str) -> str:
    """Lower-case ASCII letters only, as SQLite's ``lower()`` does (one rule on every store)."""
    return text.translate(_ASCII_LOWER)


_ASCII_LOWER = str.maketrans("ABCDEFGHIJKLMNOPQRSTUVWXYZ", "abcdefghijklmnopqrstuvwxyz")


def lateness_s(deadline: datetime, delivered_at: datetime | None) -> float | None:
    """Seconds the delivery arrived after its deadline (negative: early); None if not yet."""
    if delivered_at is None:
        return None
    return round((delivered_at - deadline).total_seconds(), 3)


__all__ = ["HistoryFilter", "ascii_lower", "lateness_s"]
