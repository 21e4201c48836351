"""Robot workers driving their robots in a world of their own process, wired by the bootstrap.

The world, both workers and an API's observer run in this test's event loop (each on
its own WebSocket to 127.0.0.1), on a real database; the multi-process version is
tests/integration/test_world_processes.py.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections import Counter
from collections.abc import AsyncIterator
from datetime import timedelta
from typing import Any

import httpx
from sqlalchemy import select

from app import bootstrap
from app.accounts.service import AccountService
from app.container import Container
from app.core.config import Settings
from app.core.roles import Role
from app.db.tables import DeliveryEventRow, DeliveryRow
from app.main import create_app
from app.scheduler.model import Actor
from app.world.server import WorldServer

PAIRS = [("room2", "room1"), ("room3", "room4"), ("room4", "room2"), ("room1", "room3")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def world_settings(database_url: str, **extra: Any) -> Settings:
    return Settings(
        database_url=database_url,
        world="office-two-robots",
        world_url=f"ws://127.0.0.1:{free_port()}",
        world_token="remote-workers-test-token",
        sim_speed=0.0,
        world_tick_deadline_s=0.5,
        **extra,
    )


@contextlib.asynccontextmanager
async def world_process(container: Container) -> AsyncIterator[WorldServer]:
    server = await bootstrap.build_world(container)
    stop = asyncio.Event()
    task = asyncio.create_task(server.run(stop))
    await asyncio.wait_for(server.ready.wait(), timeout=10)
    try:
        yield server
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=10)


async def wait_done(container: Container, ids: list[int], seconds: float) -> Counter[str]:
    statuses: Counter[str] = Counter()
    for _ in range(int(seconds * 10)):  # bounded
        async with container.db.read_session() as session:
            rows = await session.scalars(select(DeliveryRow.status).where(DeliveryRow.id.in_(ids)))
            statuses = Counter(s.value for s in rows)
        if sum(statuses[s] for s in ("done", "failed", "cancelled")) == len(ids):
            return statuses
        await asyncio.sleep(0.1)
    raise AssertionError(f"not all finished: {statuses}")


async def test_two_workers_deliver_in_one_world_and_an_api_shows_both_robots(
    database_url: str,
) -> None:
    settings = world_settings(database_url)
    container = bootstrap.build(settings)
    user = await AccountService(container.db, container.clock).create_user(
        "alice", "alice-pass-phrase-7", Role.MEMBER
    )
    actor = Actor(user.id, user.role)
    stop = asyncio.Event()
    try:
        async with world_process(container) as world, contextlib.AsyncExitStack() as stack:
            workers = [
                await stack.enter_async_context(bootstrap.running_worker(container, robot))
                for robot in ("r1", "r2")
            ]
            tasks = [asyncio.create_task(w.run(stop)) for w in workers]
            deadline = container.clock.now() + timedelta(hours=1)
            ids = [
                (
                    await container.queue.submit(
                        actor, from_room=src, to_room=dst, deadline=deadline
                    )
                ).id
                for src, dst in PAIRS
            ]
            container.wake_workers()
            statuses = await wait_done(container, ids, seconds=240)
            # an API process with the world's URL runs no robot and shows the world's
            app = create_app(settings.model_copy(update={"admin_password": None}))
            async with app.router.lifespan_context(app):
                api: Container = app.state.container
                for _ in range(100):  # bounded: 10 s
                    if set(api.hub.last_robot) == {"r1", "r2"}:
                        break
                    await asyncio.sleep(0.1)
                shown = dict(api.hub.last_robot)
                transport = httpx.ASGITransport(app=app)
                async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
                    r = await client.post(
                        "/api/auth/token",
                        data={"username": "alice", "password": "alice-pass-phrase-7"},
                    )
                    token = r.json()["access_token"]
                    listed = (
                        await client.get(
                            "/api/robots", headers={"Authorization": f"Bearer {token}"}
                        )
                    ).json()
            stop.set()
            await asyncio.wait_for(asyncio.gather(*tasks), timeout=30)
            assert world.min_distance is not None
            assert world.min_distance >= 2 * world.fleet.config.robot.radius - 1.0
            poses = {r: world.fleet.pose(r) for r in ("r1", "r2")}
        async with container.db.read_session() as session:
            events = list(
                await session.scalars(
                    select(DeliveryEventRow).where(DeliveryEventRow.delivery_id.in_(ids))
                )
            )
    finally:
        await container.close()
    assert statuses == Counter({"done": len(PAIRS)})
    done = Counter(e.delivery_id for e in events if e.kind == "done")
    assert set(done.values()) == {1} and len(done) == len(PAIRS)
    assert {e.robot_id for e in events if e.kind == "module_done"} == {"r1", "r2"}
    for robot, pose in poses.items():
        assert shown[robot]["pose"]["x"] == round(pose.x, 1)  # the world's pose, not a copy's
    assert {r["id"]: r["pose"]["x"] for r in listed["data"]} == {
        robot: round(pose.x, 1) for robot, pose in poses.items()
    }
    assert all(s.steps > 0 for s in (w.stats for w in workers))
