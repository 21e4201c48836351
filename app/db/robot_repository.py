"""The robots table: what each worker last wrote about its robot, and its snapshot."""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime
from typing import Any, cast

from sqlalchemy import Insert, Table, bindparam, exists, insert, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.ext.asyncio import AsyncConnection, AsyncSession

from app.core.robot_state import RobotState
from app.db.engine import Database
from app.db.tables import RobotRow, RobotStatusRow

_ROBOTS = cast(Table, RobotRow.__table__)
_STATUS_LOG = cast(Table, RobotStatusRow.__table__)


def _state(row: RobotRow) -> RobotState:
    return RobotState(
        id=row.id,
        status=row.status,
        step=row.step,
        believed_room=row.believed_room,
        true_room=row.true_room,
        x=row.x,
        y=row.y,
        heading=row.heading,
        module=row.module,
        behaviour=row.behaviour,
        carrying=row.carrying,
        updated_at=row.updated_at,
    )


_STATE_COLUMNS = (
    "status",
    "step",
    "believed_room",
    "true_room",
    "x",
    "y",
    "heading",
    "module",
    "behaviour",
    "carrying",
    "heartbeat_at",
    "updated_at",
)


def _upsert(postgres: bool, columns: tuple[str, ...]) -> Insert:
    dialect_insert = postgresql.insert if postgres else sqlite.insert
    statement = dialect_insert(_ROBOTS).values({c: bindparam(c) for c in ("id", *columns)})
    return statement.on_conflict_do_update(
        index_elements=[_ROBOTS.c.id], set_={c: statement.excluded[c] for c in columns}
    )


# Built once (they are the same every time): (postgres, with a snapshot) → statement.
_UPSERTS = {
    (postgres, with_snapshot): _upsert(
        postgres, (*_STATE_COLUMNS, "snapshot") if with_snapshot else _STATE_COLUMNS
    )
    for postgres in (False, True)
    for with_snapshot in (False, True)
}
# A status-log row unless the robot's row already has this status (new robot: a row).
_LOG_STATUS = insert(_STATUS_LOG).from_select(
    ["robot_id", "status", "at"],
    select(
        bindparam("robot_id", type_=_STATUS_LOG.c.robot_id.type),
        bindparam("status", type_=_STATUS_LOG.c.status.type),
        bindparam("at", type_=_STATUS_LOG.c.at.type),
    ).where(
        ~exists().where(
            _ROBOTS.c.id == bindparam("robot_id"), _ROBOTS.c.status == bindparam("status")
        )
    ),
)


async def write_robot(
    session: AsyncSession | AsyncConnection,
    state: RobotState,
    now: datetime,
    snapshot: Mapping[str, Any] | None = None,
    *,
    postgres: bool,
) -> None:
    """Write the robot's row (and, when given, its simulator snapshot) in ``session``
    (a session, or a unit of work's connection).

    Two statements, neither of which reads the row back (its snapshot is some 20 KB):
    a status-log row when the status changed (or the robot is new; the statistics' time
    shares come from these rows), then an upsert of the row.
    """
    status = str(state.status)
    await session.execute(_LOG_STATUS, {"robot_id": state.id, "status": status, "at": now})
    values: dict[str, Any] = {
        "id": state.id,
        "status": status,
        "step": state.step,
        "believed_room": state.believed_room,
        "true_room": state.true_room,
        "x": state.x,
        "y": state.y,
        "heading": state.heading,
        "module": state.module,
        "behaviour": state.behaviour,
        "carrying": state.carrying,
        "heartbeat_at": now,
        "updated_at": now,
    }
    if snapshot is not None:
        values["snapshot"] = dict(snapshot)
    await session.execute(_UPSERTS[postgres, snapshot is not None], values)


class SqlRobotStore:
    """Reads and writes ``robots`` rows; one short transaction per call."""

    def __init__(self, db: Database) -> None:
        self._db = db

    async def save(
        self, state: RobotState, now: datetime, snapshot: dict[str, Any] | None = None
    ) -> None:
        """Write the robot's state (and, when given, its simulator snapshot)."""
        async with self._db.session.begin() as session:
            await write_robot(session, state, now, snapshot, postgres=not self._db.is_sqlite)

    async def snapshot(self, robot_id: str) -> dict[str, Any] | None:
        """The last saved simulator snapshot of the robot, or None."""
        async with self._db.read_session() as session:
            row = await session.get(RobotRow, robot_id)
            return None if row is None else row.snapshot

    async def all(self) -> list[RobotState]:
        async with self._db.read_session() as session:
            rows = await session.scalars(select(RobotRow).order_by(RobotRow.id))
            return [_state(r) for r in rows]
