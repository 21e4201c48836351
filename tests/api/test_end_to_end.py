"""End to end through the API with the real robot worker at full speed."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any

import httpx
import pytest
from asgi_lifespan import LifespanManager

from app.core.clock import ManualClock
from app.core.config import Settings
from app.core.roles import Role
from app.main import create_app
from tests.api.conftest import ADMIN_PASSWORD, Api

pytestmark = pytest.mark.parametrize("backend", ["sqlite"], indirect=True)


@pytest.fixture
async def live_api(database_url: str) -> AsyncIterator[Api]:
    settings = Settings(
        database_url=database_url, admin_password=ADMIN_PASSWORD, run_worker=True, sim_speed=0
    )
    app = create_app(settings)
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://errand") as client:
            yield Api(app, client, ManualClock())


async def wait_until_done(
    api: Api, headers: dict[str, str], ids: list[int]
) -> list[dict[str, Any]]:
    """Poll the deliveries (bounded: 60 s) while the worker runs in the same loop."""
    for _ in range(600):
        views = [
            (await api.client.get(f"/api/deliveries/{i}", headers=headers)).json() for i in ids
        ]
        if all(v["status"] in {"done", "failed"} for v in views):
            return views
        await asyncio.sleep(0.1)
    raise AssertionError([(v["id"], v["status"]) for v in views])


async def test_two_members_critical_reorders_and_everything_is_delivered(live_api: Api) -> None:
    api = live_api
    operator = await api.sign_in("admin", ADMIN_PASSWORD)
    # Hold the robot still while the queue is being set up, so the order is observable.
    await api.client.put("/api/world/speed", json={"speed": 0.001}, headers=operator)
    alice = await api.add_user("alice", Role.MEMBER)
    bob = await api.add_user("bob", Role.MEMBER)

    async def submit(headers: dict[str, str], a: str, b: str, due: int) -> int:
        r = await api.client.post(
            "/api/deliveries",
            json={"from_room": a, "to_room": b, "due_in_s": due},
            headers=headers,
        )
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    first = await submit(alice, "room2", "room1", 600)
    second = await submit(alice, "room3", "room4", 900)
    third = await submit(bob, "room4", "room2", 1200)
    queue = (await api.client.get("/api/queue", headers=bob)).json()["data"]
    assert [q["id"] for q in queue] == [first, second, third]

    r = await api.client.post(
        f"/api/deliveries/{third}/feedback", json={"kind": "critical"}, headers=bob
    )
    assert r.status_code == 200
    queue = (await api.client.get("/api/queue", headers=bob)).json()["data"]
    waiting = [q["id"] for q in queue if q["dispatch"] != "in_progress"]
    assert waiting[0] == third, queue

    await api.client.put("/api/world/speed", json={"speed": 0}, headers=operator)
    views = await wait_until_done(api, operator, [first, second, third])
    assert [v["status"] for v in views] == ["done", "done", "done"]
    for v in views:
        kinds = [e["kind"] for e in v["events"]]
        assert kinds.count("done") == 1 and "claimed" in kinds
    done_at = {v["id"]: v["finished_at"] for v in views}
    # Critical: bob's task is finished before alice's second, submitted earlier.
    assert done_at[third] < done_at[second]
    robots = (await api.client.get("/api/robots", headers=alice)).json()["data"]
    assert robots[0]["id"] == "r1" and robots[0]["pose"] is not None


async def test_two_robots_share_one_office_and_split_the_work(database_url: str) -> None:
    settings = Settings(
        database_url=database_url,
        admin_password=ADMIN_PASSWORD,
        run_worker=True,
        sim_speed=0,
        world="office-two-robots",
    )
    app = create_app(settings)
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://errand") as client:
            api = Api(app, client, ManualClock())
            alice = await api.add_user("alice", Role.MEMBER)
            ids = []
            # one delivery on each side of the office; which robot takes which is the planner's
            for a, b in (("room3", "room1"), ("room4", "room2")):
                r = await client.post(
                    "/api/deliveries",
                    json={"from_room": a, "to_room": b, "due_in_s": 3600},
                    headers=alice,
                )
                ids.append(r.json()["id"])
            operator = await api.sign_in("admin", ADMIN_PASSWORD)
            views = await wait_until_done(api, operator, ids)
            robots = (await client.get("/api/robots", headers=alice)).json()["data"]
    # Both robots work and every delivery ends exactly once.  (Robots meeting in a doorway
    # can still make one give up: the behaviours are tuned for one robot; docs/PERFORMANCE.md.)
    assert {v["status"] for v in views} <= {"done", "failed"} and "done" in {
        v["status"] for v in views
    }
    for v in views:
        kinds = [e["kind"] for e in v["events"]]
        assert kinds.count("done") + kinds.count("failed") == 1
    workers = {e["robot_id"] for v in views for e in v["events"] if e["kind"] == "claimed"}
    assert workers == {"r1", "r2"}
    assert sorted(r["id"] for r in robots) == ["r1", "r2"]
