"""The world_checkpoints table: the newest checkpoint of each world process's office."""

from __future__ import annotations

from typing import Any

from app.core.clock import Clock
from app.db.engine import Database
from app.db.tables import WorldCheckpointRow


class SqlWorldStore:
    """Loads and replaces a world's checkpoint; one short transaction per call."""

    def __init__(self, db: Database, clock: Clock) -> None:
        self._db = db
        self._clock = clock

    async def load(self, world: str) -> dict[str, Any] | None:
        """The newest checkpoint of ``world``, or None."""
        async with self._db.read_session() as session:
            row = await session.get(WorldCheckpointRow, world)
            return None if row is None else row.state

    async def save(self, world: str, step: int, state: dict[str, Any]) -> None:
        """Replace ``world``'s checkpoint with ``state`` (taken at ``step``)."""
        now = self._clock.now()
        async with self._db.session.begin() as session:
            row = await session.get(WorldCheckpointRow, world)
            if row is None:
                session.add(WorldCheckpointRow(world=world, step=step, state=state, updated_at=now))
            else:
                row.step, row.state, row.updated_at = step, state, now
