"""The robots table: what each worker last wrote about its robot, and its snapshot."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import select

from app.core.robot_state import RobotState
from app.db.engine import Database
from app.db.tables import RobotRow, RobotStatusRow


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


class SqlRobotStore:
    """Reads and writes ``robots`` rows; one short transaction per call."""

    def __init__(self, db: Database) -> None:
        self._db = db

    async def save(
        self, state: RobotState, now: datetime, snapshot: dict[str, Any] | None = None
    ) -> None:
        """Write the robot's state (and, when given, its simulator snapshot)."""
        async with self._db.session.begin() as session:
            row = await session.get(RobotRow, state.id)
            if row is None or row.status != state.status:
                # a change of status: the statistics' time shares come from these rows
                session.add(RobotStatusRow(robot_id=state.id, status=str(state.status), at=now))
            if row is None:
                row = RobotRow(id=state.id, updated_at=now, step=0, status=state.status)
                session.add(row)
            row.status = state.status
            row.step = state.step
            row.believed_room = state.believed_room
            row.true_room = state.true_room
            row.x, row.y, row.heading = state.x, state.y, state.heading
            row.module, row.behaviour, row.carrying = state.module, state.behaviour, state.carrying
            row.heartbeat_at = now
            row.updated_at = now
            if snapshot is not None:
                row.snapshot = snapshot

    async def snapshot(self, robot_id: str) -> dict[str, Any] | None:
        """The last saved simulator snapshot of the robot, or None."""
        async with self._db.read_session() as session:
            row = await session.get(RobotRow, robot_id)
            return None if row is None else row.snapshot

    async def all(self) -> list[RobotState]:
        async with self._db.read_session() as session:
            rows = await session.scalars(select(RobotRow).order_by(RobotRow.id))
            return [_state(r) for r in rows]
