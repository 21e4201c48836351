"""The queue's repository port: what the service needs from storage, as a Protocol.

One :class:`QueueUnit` is one transaction: everything a service call reads and writes
through it commits together or not at all.  ``QueueStore.transaction()`` opens a
writing unit (commit on normal exit, rollback on an exception); ``QueueStore.snapshot()``
opens a read-only one.  Two implementations pass the same contract suite:
``app.db.queue_repository.SqlQueueStore`` (SQLite and PostgreSQL) and
``app.scheduler.fake.InMemoryQueueStore``.

Locking contract (PostgreSQL; SQLite serialises writers with ``BEGIN IMMEDIATE``):
``get_delivery(for_update=True)``, ``held_by`` and ``held_and_expired`` lock the rows
they return until the unit ends; ``claim_candidate`` locks its row only if no other
transaction holds it (``SKIP LOCKED``) and returns None otherwise.

Deliveries are returned as detached copies: changing one changes nothing until
``save_delivery``.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from datetime import datetime
from typing import Any, Protocol

from app.core.robot_state import RobotState
from app.scheduler.model import (
    Delivery,
    DeliveryStatus,
    EventRecord,
    LibraryEntry,
    NewEvent,
    QueueEntry,
    TravelStat,
)
from app.scheduler.sharing import RobotSeen


@dataclass(frozen=True, slots=True)
class DeliveryQuery:
    """Which deliveries :meth:`QueueUnit.list_deliveries` returns: those matching every
    given filter, newest (highest id) first, ``limit`` of them from ``offset`` on.

    ``since`` ≤ ``created_at`` < ``until``; ``note_contains`` is a substring of the
    note, ASCII letters matched in any case (``%`` and ``_`` are plain characters);
    ``before_id`` keeps only ids below it (the history's cursor).
    """

    user_id: int | None = None
    status: DeliveryStatus | None = None
    command: str | None = None
    from_room: str | None = None
    to_room: str | None = None
    since: datetime | None = None
    until: datetime | None = None
    note_contains: str | None = None
    before_id: int | None = None
    limit: int = 100
    offset: int = 0


class QueueUnit(Protocol):
    """The queue's storage inside one transaction."""

    async def add_delivery(self, delivery: Delivery) -> Delivery:
        """Store a new delivery (its ``id`` is ignored) and return it with its id."""
        ...

    async def add_deliveries(self, deliveries: Sequence[Delivery]) -> list[Delivery]:
        """Store new deliveries in one go; ids increase in list order."""
        ...

    async def get_delivery(self, delivery_id: int, *, for_update: bool = False) -> Delivery | None:
        """The delivery, or None; ``for_update`` locks it (waiting for other holders)."""
        ...

    async def save_delivery(self, delivery: Delivery) -> None:
        """Write every management field of an existing delivery."""
        ...

    async def list_deliveries(self, query: DeliveryQuery) -> list[Delivery]:
        """The deliveries ``query`` selects (see :class:`DeliveryQuery`)."""
        ...

    async def pickup_times(self, delivery_ids: Collection[int]) -> dict[int, datetime]:
        """When each of these deliveries first finished a subtask (its first checkpoint
        event), for those that have; for a ``deliver`` that is when the object was picked up.
        """
        ...

    async def open_entries(self) -> list[QueueEntry]:
        """The ordering fields of every open (non-terminal) delivery, in id order."""
        ...

    async def held_by(self, robot_id: str) -> list[Delivery]:
        """Open deliveries whose ``robot_id`` is this robot, locked, in id order."""
        ...

    async def claim_candidate(self, delivery_id: int, now: datetime) -> Delivery | None:
        """Lock and return the delivery if it is still claimable and nobody holds its lock.

        Claimable: ``queued`` without a robot, or ``active`` with a lease that expired
        at or before ``now``.
        """
        ...

    async def queued_at(self, room: str) -> list[Delivery]:
        """Queued deliveries without a robot whose ``next_room`` is ``room`` (not locked)."""
        ...

    async def held_and_expired(
        self, robot_id: str, now: datetime
    ) -> tuple[list[Delivery], list[Delivery]]:
        """In one read, both locked and in id order: the open deliveries whose
        ``robot_id`` is this robot (:meth:`held_by`), and the waiting deliveries whose
        ``hold_until`` is at or before ``now`` (anyone's).  A delivery in both lists is
        one object in both, so ending its hold changes what the first list holds."""
        ...

    async def append_events(self, events: Sequence[NewEvent]) -> None:
        """Append events in order (their ids increase in that order)."""
        ...

    async def events_for(
        self, delivery_id: int, *, limit: int = 1000, before: int | None = None
    ) -> list[EventRecord]:
        """A delivery's newest ``limit`` events with ``id < before`` (any id when None),
        returned oldest first.  The newest page always holds the terminal event."""
        ...

    async def events_since(self, after_id: int, *, limit: int = 1000) -> list[EventRecord]:
        """All events with ``id > after_id``, oldest first (for the live stream)."""
        ...

    async def latest_library(self, command: str) -> LibraryEntry | None:
        """The newest version of a command's library entry, or None."""
        ...

    async def library(self) -> list[LibraryEntry]:
        """The newest version of every command's entry, by command name."""
        ...

    async def add_library_version(
        self,
        command: str,
        definition: Mapping[str, Any],
        *,
        at: datetime,
        created_by: int | None,
        reason: str | None,
    ) -> LibraryEntry:
        """Store the next version (1 + the newest) of a command's definition."""
        ...

    async def travel_costs(self) -> dict[tuple[str, str], TravelStat]:
        """Every learned ``(origin, target)`` cost."""
        ...

    async def record_travel(self, origin: str, target: str, steps: float) -> None:
        """Fold one observation into the running mean of ``(origin, target)``."""
        ...

    async def record_etas(
        self, etas: Mapping[int, tuple[datetime | None, datetime | None]]
    ) -> None:
        """Store the optimiser's (pick-up, delivery) estimates of these open deliveries and
        clear them on every other open one.  Only this writes them (``save_delivery``
        leaves them as they are)."""
        ...

    async def ensure_robot(self, robot_id: str, now: datetime) -> None:
        """Make sure the robot exists (a parked robot if it is new)."""
        ...

    async def robot_rooms(self) -> dict[str, str | None]:
        """Every robot's believed room (as its worker last wrote it)."""
        ...

    async def save_robot(
        self, state: RobotState, now: datetime, snapshot: Mapping[str, Any] | None = None
    ) -> None:
        """Write the robot's last state (and, when given, its world's snapshot) as part of
        this unit: a worker's report and the world it reports from commit together."""
        ...

    async def robots_seen(self) -> list[RobotSeen]:
        """Every robot's status, believed room and when its worker last wrote them."""
        ...


class QueueStore(Protocol):
    """Opens units of work on the queue."""

    def transaction(self) -> AbstractAsyncContextManager[QueueUnit]:
        """A writing unit: commits on normal exit, rolls back on an exception."""
        ...

    def snapshot(self) -> AbstractAsyncContextManager[QueueUnit]:
        """A read-only unit (never blocks writers)."""
        ...
