"""The queue's repository: the SQL behind :class:`app.scheduler.ports.QueueStore`.

All of the queue's SQL lives here.  One :class:`SqlQueueUnit` wraps one session and
one transaction.  On PostgreSQL, rows the service will change are locked with
``SELECT … FOR UPDATE``; claiming uses ``FOR UPDATE SKIP LOCKED`` so that robots
claiming at the same moment pass over each other's rows instead of queueing behind
them.  On SQLite, write transactions begin with ``BEGIN IMMEDIATE`` (see
``app.db.engine``): one writer at a time, so the same code is safe there too.
"""

from __future__ import annotations

import functools
from collections.abc import AsyncIterator, Collection, Mapping, Sequence
from contextlib import asynccontextmanager
from dataclasses import fields, replace
from datetime import datetime
from itertools import starmap
from typing import Any, cast

from sqlalchemy import (
    Insert,
    Integer,
    Select,
    Table,
    Update,
    and_,
    bindparam,
    case,
    func,
    insert,
    or_,
    select,
    update,
)
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncConnection, AsyncSession

from app.core.robot_state import RobotState
from app.db.engine import Database
from app.db.robot_repository import write_robot
from app.db.tables import (
    DeliveryEventRow,
    DeliveryRow,
    DoorStateRow,
    LibraryEntryRow,
    RobotRow,
    TravelCostRow,
)
from app.scheduler.errors import InvalidTransition
from app.scheduler.history import ascii_lower
from app.scheduler.model import (
    OPEN_STATUSES,
    Delivery,
    DeliveryStatus,
    EventKind,
    EventRecord,
    LibraryEntry,
    NewEvent,
    Order,
    Plan,
    QueueEntry,
    TravelStat,
)
from app.scheduler.ports import DeliveryQuery, QueueStore
from app.scheduler.sharing import RobotSeen
from app.scheduler.stalls import SET_ASIDE_KINDS, set_aside_room

_OPEN = sorted(OPEN_STATUSES)
_DELIVERIES = cast(Table, DeliveryRow.__table__)
_EVENTS = cast(Table, DeliveryEventRow.__table__)
ORDER_COLUMNS = tuple(f.name for f in fields(Order))
"""The columns that hold a delivery's :class:`Order`, each named as the field it holds."""
_ENTRY_COLUMNS = tuple(f.name for f in fields(QueueEntry) if f.name not in ("id", "order"))
"""The other columns of a :class:`QueueEntry`, in its order."""
_OPEN_ENTRIES = (
    select(
        _DELIVERIES.c.id,
        *(_DELIVERIES.c[name] for name in ORDER_COLUMNS),
        *(_DELIVERIES.c[name] for name in _ENTRY_COLUMNS),
    )
    .where(_DELIVERIES.c.status.in_(_OPEN))
    .order_by(_DELIVERIES.c.id)
)


class SqlQueueStore:
    """Units of work on a :class:`~app.db.engine.Database`."""

    def __init__(self, db: Database) -> None:
        self.db = db

    @asynccontextmanager
    async def transaction(self) -> AsyncIterator[SqlQueueUnit]:
        """A write transaction: commits on normal exit, rolls back on an exception."""
        async with self.db.session() as session, session.begin():
            yield SqlQueueUnit(session, postgres=not self.db.is_sqlite)

    @asynccontextmanager
    async def snapshot(self) -> AsyncIterator[SqlQueueUnit]:
        """A read transaction (never takes SQLite's write lock)."""
        async with self.db.read_session() as session, session.begin():
            yield SqlQueueUnit(session, postgres=not self.db.is_sqlite)


_D = _DELIVERIES.c
_SELECT_DELIVERIES = select(*_DELIVERIES.c)
"""Whole delivery rows, as plain rows of the table (no ORM entities: a unit's reads and
writes of deliveries are its own statements, :meth:`SqlQueueUnit.save_delivery`)."""


_TRAVEL = cast(Table, TravelCostRow.__table__)
_ROBOTS = cast(Table, RobotRow.__table__)
_SELECT_EVENTS = select(*_EVENTS.c)


def _events_for(before: bool) -> Select[Any]:
    c = _EVENTS.c
    query = _SELECT_EVENTS.where(
        c.delivery_id == bindparam("delivery_id", type_=c.delivery_id.type)
    )
    if before:
        query = query.where(c.id < bindparam("before", type_=c.id.type))
    return query.order_by(c.id.desc()).limit(bindparam("limit", type_=Integer()))


def _held_and_expired(postgres: bool) -> Select[Any]:
    statement = _SELECT_DELIVERIES.where(
        or_(
            and_(
                _D.robot_id == bindparam("robot_id", type_=_D.robot_id.type), _D.status.in_(_OPEN)
            ),
            and_(
                _D.status == DeliveryStatus.WAITING,
                _D.hold_until <= bindparam("now", type_=_D.hold_until.type),
            ),
        )
    ).order_by(_D.id)
    return statement.with_for_update() if postgres else statement


# A robot's open deliveries and the ended Wait holds, locked on PostgreSQL: read by every
# report, claim and heartbeat, so built once.
_HELD_AND_EXPIRED = {postgres: _held_and_expired(postgres) for postgres in (False, True)}

# A delivery's latest events (before an id or not), built once: the planner reads them
# in every report, and a statement built afresh costs its construction and cache key.
_EVENTS_FOR = {before: _events_for(before) for before in (False, True)}
_TRAVEL_COSTS = select(*_TRAVEL.c)
_ROBOT_ROOMS = select(_ROBOTS.c.id, _ROBOTS.c.believed_room)
_ROBOT_EXISTS = select(_ROBOTS.c.id).where(_ROBOTS.c.id == bindparam("robot_id"))
_SAVES_KEPT = 512
_SAVES: dict[tuple[str, ...], Update] = {}
"""``UPDATE deliveries`` of these management columns, one statement per set of columns
(built once: a statement reused is not analysed again)."""


def _save_statement(columns: tuple[str, ...]) -> Update:
    statement = _SAVES.get(columns)
    if statement is None:
        statement = (
            update(_DELIVERIES)
            .where(_D.id == bindparam("key_id"))
            .values({c: bindparam(f"new_{c}", type_=_D[c].type) for c in columns})
        )
        if len(_SAVES) < _SAVES_KEPT:  # a handful of sets in practice; never unbounded
            _SAVES[columns] = statement
    return statement


def _travel_upsert(postgres: bool) -> Insert:
    statement = (postgresql.insert if postgres else sqlite.insert)(_TRAVEL).values(
        origin=bindparam("origin"),
        target=bindparam("target"),
        mean_steps=bindparam("steps"),
        samples=1,
    )
    c = _TRAVEL.c
    return statement.on_conflict_do_update(
        index_elements=[c.origin, c.target],
        set_={
            "mean_steps": c.mean_steps
            + (statement.excluded.mean_steps - c.mean_steps) / (c.samples + 1),
            "samples": c.samples + 1,
        },
    )


_TRAVEL_UPSERTS = {postgres: _travel_upsert(postgres) for postgres in (False, True)}


@functools.lru_cache(maxsize=64)
def _eta_statement(count: int) -> Update:
    """Estimates for ``count`` deliveries (parameters ``eta_id_k``, ``eta_pickup_k``,
    ``eta_delivered_k`` for k < count); every other open delivery that has any loses
    them.  Built once per count: a new statement every time costs its construction and
    its cache key (about 0.8 ms of CPU), and the planner writes estimates every report.
    """
    columns = _DELIVERIES.c
    stale = columns.status.in_(_OPEN) & (
        columns.eta_delivered_at.is_not(None) | columns.eta_pickup_at.is_not(None)
    )
    if not count:
        return update(_DELIVERIES).where(stale).values(eta_pickup_at=None, eta_delivered_at=None)
    ids = [bindparam(f"eta_id_{k}", type_=columns.id.type) for k in range(count)]

    def estimate(column: Any, name: str) -> Any:
        return case(
            *(
                (columns.id == ids[k], bindparam(f"{name}_{k}", type_=column.type))
                for k in range(count)
            ),
            else_=None,
        )

    return (
        update(_DELIVERIES)
        .where(columns.id.in_(ids) | stale)
        .values(
            eta_pickup_at=estimate(columns.eta_pickup_at, "eta_pickup"),
            eta_delivered_at=estimate(columns.eta_delivered_at, "eta_delivered"),
        )
    )


"""An upsert, so two robots learning the same pair at once both count."""
_ADD_ROBOTS = {
    postgres: (postgresql.insert if postgres else sqlite.insert)(_ROBOTS)
    .values(id=bindparam("robot_id"), status="parked", step=0, updated_at=bindparam("now"))
    .on_conflict_do_nothing(index_elements=[_ROBOTS.c.id])
    for postgres in (False, True)
}


def _order_of(row: Any) -> Order:
    return Order(**{name: getattr(row, name) for name in ORDER_COLUMNS})


def _order_columns(order: Order) -> dict[str, Any]:
    return {name: getattr(order, name) for name in ORDER_COLUMNS}


def _to_delivery(row: Any) -> Delivery:
    return Delivery(
        id=row.id,
        order=_order_of(row),
        note=row.note,
        created_at=row.created_at,
        updated_at=row.updated_at,
        status=row.status,
        priority=row.priority,
        feedback=row.feedback,
        feedback_at=row.feedback_at,
        hold_until=row.hold_until,
        hold_started_at=row.hold_started_at,
        checkpoint=row.checkpoint,
        module_index=row.module_index,
        sequence=None if row.sequence is None else Plan.from_json(row.sequence),
        library_version=row.library_version,
        next_room=row.next_room,
        late=row.late,
        attempts=row.attempts,
        failure_reason=row.failure_reason,
        finished_at=row.finished_at,
        robot_id=row.robot_id,
        lease_token=row.lease_token,
        lease_expires_at=row.lease_expires_at,
        suspended=row.suspended,
        eta_pickup_at=row.eta_pickup_at,
        eta_delivered_at=row.eta_delivered_at,
    )


_MANAGEMENT_COLUMNS = (
    "status",
    "priority",
    "feedback",
    "feedback_at",
    "hold_until",
    "hold_started_at",
    "checkpoint",
    "module_index",
    "sequence",
    "library_version",
    "next_room",
    "late",
    "attempts",
    "failure_reason",
    "finished_at",
    "robot_id",
    "lease_token",
    "lease_expires_at",
    "suspended",
    "updated_at",
)


def _management_fields(d: Delivery) -> dict[str, Any]:
    """The columns a save writes (the user's fields never change after submission)."""
    return {
        "status": d.status,
        "priority": d.priority,
        "feedback": d.feedback,
        "feedback_at": d.feedback_at,
        "hold_until": d.hold_until,
        "hold_started_at": d.hold_started_at,
        "checkpoint": d.checkpoint,
        "module_index": d.module_index,
        "sequence": None if d.sequence is None else d.sequence.to_json(),
        "library_version": d.library_version,
        "next_room": d.next_room,
        "late": d.late,
        "attempts": d.attempts,
        "failure_reason": d.failure_reason,
        "finished_at": d.finished_at,
        "robot_id": d.robot_id,
        "lease_token": d.lease_token,
        "lease_expires_at": d.lease_expires_at,
        "suspended": d.suspended,
        "updated_at": d.updated_at,
    }


def _to_event(row: Any) -> EventRecord:
    return EventRecord(
        id=row.id,
        delivery_id=row.delivery_id,
        kind=row.kind,
        at=row.at,
        data=row.data,
        robot_id=row.robot_id,
        actor_id=row.actor_id,
    )


def _to_library(row: LibraryEntryRow) -> LibraryEntry:
    return LibraryEntry(
        command=row.command,
        version=row.version,
        definition=row.definition,
        created_at=row.created_at,
        created_by=row.created_by,
        reason=row.reason,
    )


class SqlQueueUnit:
    """One transaction over the queue tables (see :class:`app.scheduler.ports.QueueUnit`)."""

    def __init__(self, session: AsyncSession, *, postgres: bool) -> None:
        self.session = session
        self._postgres = postgres
        # What the database holds of each delivery this unit read or wrote (its
        # management columns): a save writes only the columns that differ, and a save of
        # a delivery read earlier needs no read of its own.
        self._loaded: dict[int, dict[str, Any]] = {}
        self._connection: AsyncConnection | None = None

    async def _core(self) -> AsyncConnection:
        """The session's connection, for the unit's own Core statements.

        The same connection and transaction as the session's (ORM work, such as a new
        library version, flushes there too), without the session's per-statement work
        (its ORM execution context, autoflush, bind look-up): about 80 instead of 125 µs
        of CPU a statement.  Nothing a unit writes through it waits in the session.
        """
        connection = self._connection
        if connection is None:
            connection = self._connection = await self.session.connection()
        return connection

    async def _rows(
        self,
        statement: Select[Any],
        parameters: Mapping[str, Any] | None = None,
        *,
        lock: bool = False,
        skip: bool = False,
    ) -> list[Delivery]:
        if lock and self._postgres:
            statement = statement.with_for_update(skip_locked=skip)
        result = await (await self._core()).execute(statement, parameters)
        deliveries = []
        for row in result:
            self._loaded[row.id] = {name: getattr(row, name) for name in _MANAGEMENT_COLUMNS}
            deliveries.append(_to_delivery(row))
        return deliveries

    async def add_delivery(self, delivery: Delivery) -> Delivery:
        return (await self.add_deliveries([delivery]))[0]

    async def add_deliveries(self, deliveries: Sequence[Delivery]) -> list[Delivery]:
        if not deliveries:
            return []
        # One multi-row INSERT … RETURNING on the table, past the ORM (new rows need no
        # tracking); sort_by_parameter_order pairs the ids with the list, in order.
        result = await (await self._core()).execute(
            insert(_DELIVERIES).returning(_DELIVERIES.c.id, sort_by_parameter_order=True),
            [
                {
                    **_order_columns(d.order),
                    "note": d.note,
                    "created_at": d.created_at,
                    **_management_fields(d),
                }
                for d in deliveries
            ],
        )
        ids = [int(row[0]) for row in result]
        return [replace(d, id=i) for d, i in zip(deliveries, ids, strict=True)]

    async def get_delivery(self, delivery_id: int, *, for_update: bool = False) -> Delivery | None:
        rows = await self._rows(_SELECT_DELIVERIES.where(_D.id == delivery_id), lock=for_update)
        return rows[0] if rows else None

    async def save_delivery(self, delivery: Delivery) -> None:
        values = _management_fields(delivery)
        loaded = self._loaded.get(delivery.id)
        changed = values if loaded is None else {k: v for k, v in values.items() if loaded[k] != v}
        if not changed:
            return
        result = await (await self._core()).execute(
            _save_statement(tuple(changed)),
            {"key_id": delivery.id, **{f"new_{c}": v for c, v in changed.items()}},
        )
        if cast(Any, result).rowcount != 1:
            raise KeyError(f"delivery {delivery.id} was never added")
        self._loaded[delivery.id] = values

    async def list_deliveries(self, query: DeliveryQuery) -> list[Delivery]:
        q = query
        statement = _SELECT_DELIVERIES
        if q.user_id is not None:
            statement = statement.where(_D.user_id == q.user_id)
        if q.status is not None:
            statement = statement.where(_D.status == q.status)
        if q.command is not None:
            statement = statement.where(_D.command == q.command)
        if q.from_room is not None:
            statement = statement.where(_D.from_room == q.from_room)
        if q.to_room is not None:
            statement = statement.where(_D.to_room == q.to_room)
        if q.since is not None:
            statement = statement.where(_D.created_at >= q.since)
        if q.until is not None:
            statement = statement.where(_D.created_at < q.until)
        if q.note_contains is not None:
            # lower() folds ASCII letters on both databases (PostgreSQL also others)
            statement = statement.where(
                func.lower(_D.note).contains(ascii_lower(q.note_contains), autoescape=True)
            )
        if q.before_id is not None:
            statement = statement.where(_D.id < q.before_id)
        statement = statement.order_by(_D.id.desc()).limit(q.limit).offset(q.offset)
        return await self._rows(statement)

    async def pickup_times(self, delivery_ids: Collection[int]) -> dict[int, datetime]:
        ids = sorted(set(delivery_ids))
        if not ids:
            return {}
        result = await (await self._core()).execute(
            select(DeliveryEventRow.delivery_id, func.min(DeliveryEventRow.at))
            .where(
                DeliveryEventRow.kind == EventKind.CHECKPOINT.value,
                DeliveryEventRow.delivery_id.in_(ids),
            )
            .group_by(DeliveryEventRow.delivery_id)
        )
        return {int(i): at for i, at in result if i is not None and at is not None}

    async def open_entries(self) -> list[QueueEntry]:
        # Only the ordering columns, selected from the table rather than the entity (no
        # ORM loading): this runs for every ranking of the whole queue.
        result = await (await self._core()).execute(_OPEN_ENTRIES)
        end = 1 + len(ORDER_COLUMNS)
        return [QueueEntry(row[0], Order(*row[1:end]), *row[end:]) for row in result]

    async def held_by(self, robot_id: str) -> list[Delivery]:
        return await self._rows(
            _SELECT_DELIVERIES.where(_D.robot_id == robot_id, _D.status.in_(_OPEN)).order_by(_D.id),
            lock=True,
        )

    async def claim_candidate(self, delivery_id: int, now: datetime) -> Delivery | None:
        # The claimability test is repeated under the lock: another robot may have taken
        # the row between the ranking read and this statement.
        rows = await self._rows(
            _SELECT_DELIVERIES.where(
                _D.id == delivery_id,
                or_(
                    and_(_D.status == DeliveryStatus.QUEUED, _D.robot_id.is_(None)),
                    and_(_D.status == DeliveryStatus.ACTIVE, _D.lease_expires_at <= now),
                ),
            ),
            lock=True,
            skip=True,
        )
        if not rows:
            return None
        if rows[0].status == DeliveryStatus.QUEUED and await set_aside_at_closed_doors(
            self.session, [delivery_id]
        ):
            return None  # set aside at a door that is still closed
        return rows[0]

    async def queued_at(self, room: str) -> list[Delivery]:
        return await self._rows(
            _SELECT_DELIVERIES.where(
                _D.next_room == room,
                _D.status == DeliveryStatus.QUEUED,
                _D.robot_id.is_(None),
            ).order_by(_D.id)
        )

    async def held_and_expired(
        self, robot_id: str, now: datetime
    ) -> tuple[list[Delivery], list[Delivery]]:
        rows = await self._rows(
            _HELD_AND_EXPIRED[self._postgres], {"robot_id": robot_id, "now": now}
        )
        held: list[Delivery] = []
        expired: list[Delivery] = []
        for d in rows:  # one object in both lists
            if d.robot_id == robot_id and d.status in OPEN_STATUSES:
                held.append(d)
            if (
                d.status is DeliveryStatus.WAITING
                and d.hold_until is not None
                and d.hold_until <= now
            ):
                expired.append(d)
        return held, expired

    async def append_events(self, events: Sequence[NewEvent]) -> None:
        if not events:
            return
        # One executemany on the table, as in add_deliveries: ids follow list order (the
        # live feed's order); the rows are not needed back.
        await (await self._core()).execute(
            insert(_EVENTS),
            [
                {
                    "delivery_id": e.delivery_id,
                    "at": e.at,
                    "kind": e.kind.value,
                    "robot_id": e.robot_id,
                    "actor_id": e.actor_id,
                    "data": dict(e.data),
                }
                for e in events
            ],
        )

    async def events_for(
        self, delivery_id: int, *, limit: int = 1000, before: int | None = None
    ) -> list[EventRecord]:
        parameters: dict[str, Any] = {"delivery_id": delivery_id, "limit": max(0, limit)}
        if before is not None:
            parameters["before"] = before
        rows = await (await self._core()).execute(_EVENTS_FOR[before is not None], parameters)
        return [_to_event(r) for r in reversed(rows.all())]

    async def events_since(self, after_id: int, *, limit: int = 1000) -> list[EventRecord]:
        rows = await self.session.scalars(
            select(DeliveryEventRow)
            .where(DeliveryEventRow.id > after_id)
            .order_by(DeliveryEventRow.id)
            .limit(limit)
        )
        return [_to_event(r) for r in rows]

    async def latest_library(self, command: str) -> LibraryEntry | None:
        row = await self.session.scalar(
            select(LibraryEntryRow)
            .where(LibraryEntryRow.command == command)
            .order_by(LibraryEntryRow.version.desc())
            .limit(1)
        )
        return None if row is None else _to_library(row)

    async def library(self) -> list[LibraryEntry]:
        newest = (
            select(LibraryEntryRow.command, func.max(LibraryEntryRow.version).label("version"))
            .group_by(LibraryEntryRow.command)
            .subquery()
        )
        rows = await self.session.scalars(
            select(LibraryEntryRow)
            .join(
                newest,
                and_(
                    LibraryEntryRow.command == newest.c.command,
                    LibraryEntryRow.version == newest.c.version,
                ),
            )
            .order_by(LibraryEntryRow.command)
        )
        return [_to_library(r) for r in rows]

    async def add_library_version(
        self,
        command: str,
        definition: Mapping[str, Any],
        *,
        at: datetime,
        created_by: int | None,
        reason: str | None,
    ) -> LibraryEntry:
        newest = await self.session.scalar(
            select(func.max(LibraryEntryRow.version)).where(LibraryEntryRow.command == command)
        )
        row = LibraryEntryRow(
            command=command,
            version=int(newest or 0) + 1,
            definition=dict(definition),
            created_at=at,
            created_by=created_by,
            reason=reason,
        )
        try:
            async with self.session.begin_nested():
                self.session.add(row)
                await self.session.flush()
        except IntegrityError as error:
            raise InvalidTransition(
                f"the library entry for {command!r} changed at the same time; try again",
                field="command",
            ) from error
        return _to_library(row)

    async def travel_costs(self) -> dict[tuple[str, str], TravelStat]:
        rows = await (await self._core()).execute(_TRAVEL_COSTS)
        return {(r.origin, r.target): TravelStat(r.mean_steps, r.samples) for r in rows}

    async def record_travel(self, origin: str, target: str, steps: float) -> None:
        await (await self._core()).execute(
            _TRAVEL_UPSERTS[self._postgres], {"origin": origin, "target": target, "steps": steps}
        )

    async def ensure_robot(self, robot_id: str, now: datetime) -> None:
        core = await self._core()
        exists = await core.scalar(_ROBOT_EXISTS, {"robot_id": robot_id})
        if exists is not None:
            return
        await core.execute(_ADD_ROBOTS[self._postgres], {"robot_id": robot_id, "now": now})

    async def record_etas(
        self, etas: Mapping[int, tuple[datetime | None, datetime | None]]
    ) -> None:
        # One statement: these deliveries get their estimates, every other open one that
        # has any loses them.
        parameters: dict[str, Any] = {}
        for k, (delivery_id, (pickup, delivered)) in enumerate(etas.items()):
            parameters[f"eta_id_{k}"] = delivery_id
            parameters[f"eta_pickup_{k}"] = pickup
            parameters[f"eta_delivered_{k}"] = delivered
        await (await self._core()).execute(_eta_statement(len(etas)), parameters)

    async def robot_rooms(self) -> dict[str, str | None]:
        result = await (await self._core()).execute(_ROBOT_ROOMS)
        return {robot_id: room for robot_id, room in result}

    async def save_robot(
        self, state: RobotState, now: datetime, snapshot: Mapping[str, Any] | None = None
    ) -> None:
        await write_robot(await self._core(), state, now, snapshot, postgres=self._postgres)

    async def robots_seen(self) -> list[RobotSeen]:
        result = await self.session.execute(
            select(RobotRow.id, RobotRow.status, RobotRow.believed_room, RobotRow.updated_at)
        )
        return list(starmap(RobotSeen, result))


async def set_aside_at_closed_doors(session: AsyncSession, ids: Collection[int]) -> dict[int, str]:
    """Of ``ids``, the deliveries set aside at a door that is still closed, with its room
    (:func:`~app.scheduler.stalls.set_aside_room`; no closed door: one small read)."""
    closed = set(await session.scalars(select(DoorStateRow.room).where(~DoorStateRow.open)))
    if not closed or not ids:
        return {}
    rows = await session.scalars(
        select(DeliveryEventRow)
        .where(
            DeliveryEventRow.delivery_id.in_(list(ids)),
            DeliveryEventRow.kind.in_([k.value for k in SET_ASIDE_KINDS]),
        )
        .order_by(DeliveryEventRow.id)
    )
    by_delivery: dict[int, list[EventRecord]] = {}
    for row in rows:
        if row.delivery_id is not None:
            by_delivery.setdefault(row.delivery_id, []).append(_to_event(row))
    found = {i: set_aside_room(events, closed) for i, events in by_delivery.items()}
    return {i: room for i, room in found.items() if room is not None}


def _conforms(store: SqlQueueStore) -> QueueStore:
    # Lets mypy prove the repository implements the port.
    return store


__all__ = ["SqlQueueStore", "SqlQueueUnit", "set_aside_at_closed_doors"]
