"""Kill the worker process (SIGKILL) mid-delivery: after a restart it completes once."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from collections import Counter
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy import select

from app.accounts.service import AccountService
from app.core.clock import WallClock
from app.core.roles import Role
from app.db.engine import Database
from app.db.queue_repository import SqlQueueStore
from app.db.tables import DeliveryEventRow, DeliveryRow
from app.robot import load_world
from app.scheduler.model import Actor
from app.scheduler.service import QueueService


def start_worker(url: str, log: Path) -> subprocess.Popen[bytes]:
    env = {
        **os.environ,
        "ERRAND_DATABASE_URL": url,
        "ERRAND_SIM_SPEED": "6",  # 6x real time: a delivery takes a few seconds
        "ERRAND_LOG_LEVEL": "INFO",
    }
    with log.open("ab") as handle:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(
            [sys.executable, "-m", "app.cli", "worker", "--robot", "r1"],
            env=env,
            stdout=handle,
            stderr=subprocess.STDOUT,
        )


async def delivery_state(db: Database, delivery_id: int) -> tuple[str, int, int]:
    async with db.read_session() as session:
        row = await session.get(DeliveryRow, delivery_id)
        assert row is not None
        return row.status.value, row.checkpoint, row.module_index


async def poll(db: Database, delivery_id: int, done: object, *, seconds: float) -> None:
    """Look at the delivery every 50 ms until ``done(state)`` or the time is up."""
    for _ in range(int(seconds / 0.05)):
        if done(await delivery_state(db, delivery_id)):  # type: ignore[operator]
            return
        await asyncio.sleep(0.05)
    raise AssertionError(f"not reached in {seconds} s: {await delivery_state(db, delivery_id)}")


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_sigkill_mid_delivery_then_restart_completes_exactly_once(
    database_url: str, db: Database, tmp_path: Path
) -> None:
    clock = WallClock()
    world = load_world()
    queue = QueueService(SqlQueueStore(db), clock, rooms=world.rooms)
    user = await AccountService(db, clock).create_user("alice", "alice-password", Role.MEMBER)
    view = await queue.submit(
        Actor(user.id, user.role),
        from_room="room2",
        to_room="room1",
        deadline=clock.now() + timedelta(minutes=30),
    )
    log = tmp_path / "worker.log"

    first = start_worker(database_url, log)
    try:
        # Wait until the parcel is picked up and the robot is on its way to room1.
        await poll(db, view.id, lambda s: s[1] >= 0 and s[2] >= 1, seconds=90)
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
    assert first.returncode == -signal.SIGKILL
    killed_state = await delivery_state(db, view.id)
    assert killed_state[0] == "active"
    async with db.read_session() as session:
        before_restart = max(await session.scalars(select(DeliveryEventRow.id)))

    second = start_worker(database_url, log)
    try:
        await poll(db, view.id, lambda s: s[0] == "done", seconds=120)
    finally:
        second.send_signal(signal.SIGTERM)
        try:
            second.wait(timeout=20)
        except subprocess.TimeoutExpired:
            second.kill()
            second.wait(timeout=10)

    async with db.read_session() as session:
        events = list(
            await session.scalars(
                select(DeliveryEventRow)
                .where(DeliveryEventRow.delivery_id == view.id)
                .order_by(DeliveryEventRow.id)
            )
        )
    kinds = Counter(e.kind for e in events)
    assert kinds["done"] == 1
    # Every module is reported done once, whatever the crash interrupted.
    done_modules = [
        (e.data["subtask"], e.data["module_index"]) for e in events if e.kind == "module_done"
    ]
    assert len(done_modules) == len(set(done_modules))
    # The pick-up was not redone after the restart: it resumed from its checkpoint.
    after = [e for e in events if e.id > before_restart and e.kind == "module_done"]
    assert after and all(e.data["subtask"] == 1 for e in after), [dict(e.data) for e in after]
    assert "restored at step" in log.read_text()
