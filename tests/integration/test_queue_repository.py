"""The queue contract over the SQL repository, on SQLite and on PostgreSQL.

The same tests as the in-memory fake (``QueueContract``), plus what only a real
database can show: rows and events written together or not at all.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable

import pytest
from sqlalchemy import func, select

from app.core.clock import ManualClock
from app.core.robot_state import RobotState, RobotStatus
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.db.tables import DeliveryEventRow, DeliveryRow, RobotStatusRow, UserRow
from app.scheduler.errors import ReportMismatch, ValidationFailed
from app.scheduler.ports import QueueStore
from app.scheduler.views import SubmitRequest
from tests.unit.scheduler.queue_contract import QueueContract
from tests.unit.scheduler.support import MEMBER_A, USERS, in_, make_service, succeeded


async def add_users(db: Database, clock: ManualClock) -> None:
    """The accounts the contract's actors stand for (deliveries reference users)."""
    async with db.session() as session, session.begin():
        for actor in USERS:
            session.add(
                UserRow(
                    id=actor.user_id,
                    username=f"user{actor.user_id}",
                    password_hash="-",
                    role=actor.role,
                    created_at=clock.now(),
                )
            )


@pytest.fixture
async def store_factory(
    db: Database, database_url: str, clock: ManualClock
) -> AsyncIterator[Callable[[], QueueStore]]:
    """Each call connects anew to the same database (a call models a restarted process)."""
    await add_users(db, clock)
    opened: list[Database] = []

    def open_store() -> QueueStore:
        database = Database.connect(database_url)
        opened.append(database)
        return SqlQueueStore(database)

    yield open_store
    for database in opened:
        await database.dispose()


class TestQueueOnSql(QueueContract):
    """Every contract test on the SQL repository (SQLite, and PostgreSQL when selected)."""

    async def test_a_batch_stores_the_valid_requests_and_refuses_the_rest(
        self, db: Database, store_factory: Callable[[], QueueStore], clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock)
        results = await service.submit_many(
            [
                (MEMBER_A, SubmitRequest("room1", "room2", in_(clock, 600))),
                (MEMBER_A, SubmitRequest("room1", "room1", in_(clock, 600))),
                (MEMBER_A, SubmitRequest("room3", "room2", in_(clock, 900))),
            ]
        )
        assert isinstance(results[1], ValidationFailed)
        assert [getattr(r, "position", None) for r in results] == [1, None, 2]
        async with db.read_session() as session:
            rows = await session.scalar(select(func.count()).select_from(DeliveryRow))
            events = await session.scalar(select(func.count()).select_from(DeliveryEventRow))
        assert (rows, events) == (2, 4)

    async def test_a_report_commits_the_robots_row_and_snapshot_and_logs_status_changes(
        self, db: Database, store_factory: Callable[[], QueueStore], clock: ManualClock
    ) -> None:
        robots = SqlRobotStore(db)

        async def statuses() -> list[str]:
            async with db.read_session() as session:
                rows = await session.scalars(select(RobotStatusRow).order_by(RobotStatusRow.id))
                return [r.status for r in rows]

        await robots.save(RobotState("r1", RobotStatus.STARTING, step=0), clock.now())
        await robots.save(RobotState("r1", RobotStatus.STARTING, step=0), clock.now())
        assert await statuses() == ["starting"]  # a new robot, then no change
        service = make_service(store_factory(), clock)
        await service.submit(MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600))
        a = await service.claim("r1", "corridor")
        assert a is not None
        world = {"step": 40, "bodies": [[1.5, 2.5]] * 200}
        done = succeeded(a, steps=40, start="corridor", end="corridor")
        working = RobotState("r1", RobotStatus.WORKING, step=40, believed_room="corridor")
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, done, robot=working, snapshot=world
        )
        assert await robots.snapshot("r1") == world
        assert await statuses() == ["starting", "working"]
        b = directive.assignment
        assert b is not None
        # a refused report leaves the row, its snapshot and the log as they were
        waiting = RobotState("r1", RobotStatus.WAITING_AT_DOOR, step=41, believed_room="room3")
        with pytest.raises(ReportMismatch):
            await service.report(
                "r1", b.delivery_id, b.lease_token, done, robot=waiting, snapshot={"step": 41}
            )
        assert await robots.snapshot("r1") == world
        assert await statuses() == ["starting", "working"]
        # a save without a snapshot keeps the last one
        await robots.save(RobotState("r1", RobotStatus.WORKING, step=60), clock.now())
        assert await robots.snapshot("r1") == world
        (state,) = await robots.all()
        assert (state.status, state.step, state.believed_room) == ("working", 60, None)
