"""A restart loses nothing: the queue, priorities, feedback and history are the same."""

from __future__ import annotations

from typing import Any

import httpx
from asgi_lifespan import LifespanManager

from app.core.clock import ManualClock
from app.core.config import Settings
from app.main import create_app
from tests.api.conftest import ADMIN_PASSWORD


async def snapshot_of_service(
    settings: Settings, clock: ManualClock, setup: bool
) -> dict[str, Any]:
    app = create_app(settings, clock=clock)
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://errand") as client:
            r = await client.post(
                "/api/auth/token", data={"username": "admin", "password": ADMIN_PASSWORD}
            )
            auth = {"Authorization": f"Bearer {r.json()['access_token']}"}
            if setup:
                ids = []
                for a, b, due in (
                    ("room2", "room1", 900),
                    ("room3", "room4", 600),
                    ("room1", "room3", 1200),
                ):
                    r = await client.post(
                        "/api/deliveries",
                        json={"from_room": a, "to_room": b, "due_in_s": due, "note": f"{a}"},
                        headers=auth,
                    )
                    ids.append(r.json()["id"])
                await client.post(
                    f"/api/deliveries/{ids[2]}/feedback", json={"kind": "critical"}, headers=auth
                )
                await client.post(
                    f"/api/deliveries/{ids[1]}/feedback", json={"kind": "wait"}, headers=auth
                )
                await client.post(f"/api/deliveries/{ids[0]}/cancel", headers=auth)
            queue = (await client.get("/api/queue", headers=auth)).json()
            details = [
                (await client.get(f"/api/deliveries/{q['id']}", headers=auth)).json()
                for q in queue["data"]
            ]
            listing = (await client.get("/api/deliveries", headers=auth)).json()
    return {"queue": queue, "details": details, "all": listing}


async def test_restart_keeps_queue_priorities_feedback_and_history(database_url: str) -> None:
    settings = Settings(database_url=database_url, admin_password=ADMIN_PASSWORD, run_worker=False)
    clock = ManualClock()
    before = await snapshot_of_service(settings, clock, setup=True)
    after = await snapshot_of_service(settings, clock, setup=False)
    assert before == after
    assert [q["feedback"] for q in before["queue"]["data"]] == ["critical", "wait"]
    assert [d["status"] for d in before["all"]["data"]] == ["queued", "waiting", "cancelled"]
    assert len(before["details"][0]["events"]) >= 3
