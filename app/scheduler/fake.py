"""An in-memory :class:`~app.scheduler.ports.QueueStore` for fast service tests.

It keeps the port's contract — detached copies, all-or-nothing units, one writer at a
time — and passes the same contract suite as the SQL repository.  Not for production:
everything is lost with the process.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Collection, Mapping, Sequence
from contextlib import asynccontextmanager
from dataclasses import dataclass, field, replace
from datetime import datetime
from typing import Any

from app.core.robot_state import RobotState
from app.scheduler.estimates import observe
from app.scheduler.history import ascii_lower
from app.scheduler.model import (
    OPEN_STATUSES,
    Delivery,
    DeliveryStatus,
    EventKind,
    EventRecord,
    LibraryEntry,
    NewEvent,
    QueueEntry,
    TravelStat,
)
from app.scheduler.ports import DeliveryQuery, QueueStore
from app.scheduler.ranking import entry_of
from app.scheduler.sharing import RobotSeen
from app.scheduler.stalls import set_aside_room


@dataclass
class _State:
    deliveries: dict[int, Delivery] = field(default_factory=dict)
    events: list[EventRecord] = field(default_factory=list)
    library: list[LibraryEntry] = field(default_factory=list)
    travel: dict[tuple[str, str], TravelStat] = field(default_factory=dict)
    robots: dict[str, str | None] = field(default_factory=dict)
    snapshots: dict[str, Mapping[str, Any]] = field(default_factory=dict)
    closed_doors: set[str] = field(default_factory=set)
    next_delivery_id: int = 1
    next_event_id: int = 1

    def copy(self) -> _State:
        # Stored values are never mutated in place (units store copies), so a shallow
        # copy of every container is a complete snapshot for rollback.
        return _State(
            deliveries=dict(self.deliveries),
            events=list(self.events),
            library=list(self.library),
            travel=dict(self.travel),
            robots=dict(self.robots),
            snapshots=dict(self.snapshots),
            closed_doors=set(self.closed_doors),
            next_delivery_id=self.next_delivery_id,
            next_event_id=self.next_event_id,
        )


class InMemoryQueueStore:
    """The queue in a dict; ``library`` seeds version 1 of each command's definition."""

    def __init__(
        self, library: Mapping[str, Mapping[str, Any]] | None = None, *, seeded_at: datetime
    ) -> None:
        self._state = _State()
        self._lock = asyncio.Lock()
        for command, definition in (library or {}).items():
            self._state.library.append(
                LibraryEntry(command, 1, definition, seeded_at, None, "default library")
            )

    def set_door(self, room: str, is_open: bool) -> None:
        """The office's door state (the SQL store reads ``door_states``)."""
        if is_open:
            self._state.closed_doors.discard(room)
        else:
            self._state.closed_doors.add(room)

    @asynccontextmanager
    async def transaction(self) -> AsyncIterator[InMemoryQueueUnit]:
        """A writing unit: changes are kept only when the block exits normally."""
        async with self._lock:
            saved = self._state.copy()
            try:
                yield InMemoryQueueUnit(self._state)
            except BaseException:
                self._state = saved
                raise

    @asynccontextmanager
    async def snapshot(self) -> AsyncIterator[InMemoryQueueUnit]:
        """A read-only unit over a copy of the current state."""
        yield InMemoryQueueUnit(self._state.copy(), read_only=True)


class InMemoryQueueUnit:
    """One unit of work over the in-memory state (see :class:`QueueUnit`)."""

    def __init__(self, state: _State, *, read_only: bool = False) -> None:
        self._s = state
        self._read_only = read_only

    def _writable(self) -> None:
        if self._read_only:
            raise RuntimeError("this unit is read-only")

    async def add_delivery(self, delivery: Delivery) -> Delivery:
        self._writable()
        stored = replace(delivery, id=self._s.next_delivery_id)
        self._s.next_delivery_id += 1
        self._s.deliveries[stored.id] = stored
        return replace(stored)

    async def add_deliveries(self, deliveries: Sequence[Delivery]) -> list[Delivery]:
        return [await self.add_delivery(d) for d in deliveries]

    async def get_delivery(self, delivery_id: int, *, for_update: bool = False) -> Delivery | None:
        found = self._s.deliveries.get(delivery_id)
        return None if found is None else replace(found)

    async def save_delivery(self, delivery: Delivery) -> None:
        self._writable()
        if delivery.id not in self._s.deliveries:
            raise KeyError(f"delivery {delivery.id} was never added")
        stored = self._s.deliveries[delivery.id]
        # the estimates are written by record_etas only
        self._s.deliveries[delivery.id] = replace(
            delivery, eta_pickup_at=stored.eta_pickup_at, eta_delivered_at=stored.eta_delivered_at
        )

    async def record_etas(
        self, etas: Mapping[int, tuple[datetime | None, datetime | None]]
    ) -> None:
        self._writable()
        for delivery_id, d in list(self._s.deliveries.items()):
            if d.status in OPEN_STATUSES:
                pickup, delivered = etas.get(delivery_id, (None, None))
                self._s.deliveries[delivery_id] = replace(
                    d, eta_pickup_at=pickup, eta_delivered_at=delivered
                )

    async def list_deliveries(self, query: DeliveryQuery) -> list[Delivery]:
        q = query
        needle = None if q.note_contains is None else ascii_lower(q.note_contains)
        found = [
            replace(d)
            for d in sorted(self._s.deliveries.values(), key=lambda d: -d.id)
            if (q.user_id is None or d.order.user_id == q.user_id)
            and (q.status is None or d.status is q.status)
            and (q.command is None or d.order.command == q.command)
            and (q.from_room is None or d.order.from_room == q.from_room)
            and (q.to_room is None or d.order.to_room == q.to_room)
            and (q.since is None or d.created_at >= q.since)
            and (q.until is None or d.created_at < q.until)
            and (needle is None or (d.note is not None and needle in ascii_lower(d.note)))
            and (q.before_id is None or d.id < q.before_id)
        ]
        return found[q.offset : q.offset + q.limit]

    async def pickup_times(self, delivery_ids: Collection[int]) -> dict[int, datetime]:
        wanted = set(delivery_ids)
        first: dict[int, datetime] = {}
        for e in self._s.events:
            if e.kind == EventKind.CHECKPOINT and e.delivery_id in wanted:
                first.setdefault(e.delivery_id, e.at)
        return first

    async def open_entries(self) -> list[QueueEntry]:
        return [
            entry_of(d)
            for d in sorted(self._s.deliveries.values(), key=lambda d: d.id)
            if d.status in OPEN_STATUSES
        ]

    async def held_by(self, robot_id: str) -> list[Delivery]:
        return [
            replace(d)
            for d in sorted(self._s.deliveries.values(), key=lambda d: d.id)
            if d.robot_id == robot_id and d.status in OPEN_STATUSES
        ]

    async def claim_candidate(self, delivery_id: int, now: datetime) -> Delivery | None:
        d = self._s.deliveries.get(delivery_id)
        if d is None:
            return None
        queued = d.status is DeliveryStatus.QUEUED and d.robot_id is None
        expired = (
            d.status is DeliveryStatus.ACTIVE
            and d.lease_expires_at is not None
            and d.lease_expires_at <= now
        )
        if queued and set_aside_room(
            (e for e in self._s.events if e.delivery_id == delivery_id), self._s.closed_doors
        ):
            return None  # set aside at a door that is still closed
        return replace(d) if queued or expired else None

    async def queued_at(self, room: str) -> list[Delivery]:
        return [
            replace(d)
            for d in sorted(self._s.deliveries.values(), key=lambda d: d.id)
            if d.status is DeliveryStatus.QUEUED and d.robot_id is None and d.next_room == room
        ]

    async def held_and_expired(
        self, robot_id: str, now: datetime
    ) -> tuple[list[Delivery], list[Delivery]]:
        held: list[Delivery] = []
        expired: list[Delivery] = []
        for stored in sorted(self._s.deliveries.values(), key=lambda d: d.id):
            mine = stored.robot_id == robot_id and stored.status in OPEN_STATUSES
            ended = (
                stored.status is DeliveryStatus.WAITING
                and stored.hold_until is not None
                and stored.hold_until <= now
            )
            if mine or ended:
                d = replace(stored)  # one copy in both lists
                if mine:
                    held.append(d)
                if ended:
                    expired.append(d)
        return held, expired

    async def append_events(self, events: Sequence[NewEvent]) -> None:
        self._writable()
        for e in events:
            self._s.events.append(
                EventRecord(
                    id=self._s.next_event_id,
                    delivery_id=e.delivery_id,
                    kind=e.kind.value,
                    at=e.at,
                    data=dict(e.data),
                    robot_id=e.robot_id,
                    actor_id=e.actor_id,
                )
            )
            self._s.next_event_id += 1

    async def events_for(
        self, delivery_id: int, *, limit: int = 1000, before: int | None = None
    ) -> list[EventRecord]:
        mine = [
            e
            for e in self._s.events
            if e.delivery_id == delivery_id and (before is None or e.id < before)
        ]
        return mine[-limit:] if limit > 0 else []

    async def events_since(self, after_id: int, *, limit: int = 1000) -> list[EventRecord]:
        return [e for e in self._s.events if e.id > after_id][:limit]

    async def latest_library(self, command: str) -> LibraryEntry | None:
        versions = [e for e in self._s.library if e.command == command]
        return max(versions, key=lambda e: e.version, default=None)

    async def library(self) -> list[LibraryEntry]:
        latest: dict[str, LibraryEntry] = {}
        for e in self._s.library:
            if e.command not in latest or e.version > latest[e.command].version:
                latest[e.command] = e
        return [latest[c] for c in sorted(latest)]

    async def add_library_version(
        self,
        command: str,
        definition: Mapping[str, Any],
        *,
        at: datetime,
        created_by: int | None,
        reason: str | None,
    ) -> LibraryEntry:
        self._writable()
        newest = await self.latest_library(command)
        entry = LibraryEntry(
            command=command,
            version=1 if newest is None else newest.version + 1,
            definition=definition,
            created_at=at,
            created_by=created_by,
            reason=reason,
        )
        self._s.library.append(entry)
        return entry

    async def travel_costs(self) -> dict[tuple[str, str], TravelStat]:
        return dict(self._s.travel)

    async def record_travel(self, origin: str, target: str, steps: float) -> None:
        self._writable()
        key = (origin, target)
        self._s.travel[key] = observe(self._s.travel.get(key), steps)

    async def ensure_robot(self, robot_id: str, now: datetime) -> None:
        self._writable()
        self._s.robots.setdefault(robot_id, None)

    async def robot_rooms(self) -> dict[str, str | None]:
        return dict(self._s.robots)

    async def save_robot(
        self, state: RobotState, now: datetime, snapshot: Mapping[str, Any] | None = None
    ) -> None:
        self._writable()
        self._s.robots[state.id] = state.believed_room
        if snapshot is not None:
            self._s.snapshots[state.id] = dict(snapshot)

    async def robots_seen(self) -> list[RobotSeen]:
        # The fake keeps each robot's room only (save_robot, claims): every robot reads as parked.
        return [RobotSeen(r, "parked", room, None) for r, room in self._s.robots.items()]


def _conforms(store: InMemoryQueueStore) -> QueueStore:
    # Lets mypy prove the fake implements the port.
    return store
