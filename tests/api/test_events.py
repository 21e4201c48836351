"""The live feed over a real HTTP server: queue events, replay by Last-Event-ID, notices."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

import httpx
import pytest
import uvicorn

from app.core.config import Settings
from app.main import create_app
from tests.api.conftest import ADMIN_PASSWORD

pytestmark = pytest.mark.parametrize("backend", ["sqlite"], indirect=True)


@dataclass
class Event:
    kind: str
    id: int | None
    data: dict[str, object]


@pytest.fixture
async def base_url(database_url: str) -> AsyncIterator[str]:
    settings = Settings(database_url=database_url, admin_password=ADMIN_PASSWORD, run_worker=False)
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=0, log_level="warning")
    )
    task = asyncio.create_task(server.serve())
    for _ in range(2400):  # bounded: 120 s (a busy machine)
        if server.started:
            break
        await asyncio.sleep(0.05)
    assert server.started
    port = server.servers[0].sockets[0].getsockname()[1]
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, timeout=20)


async def token(client: httpx.AsyncClient, name: str, password: str) -> str:
    r = await client.post("/api/auth/token", data={"username": name, "password": password})
    assert r.status_code == 200, r.text
    return str(r.json()["access_token"])


@asynccontextmanager
async def stream(
    base_url: str, access_token: str, last_event_id: int | None = None
) -> AsyncIterator[asyncio.Queue[Event]]:
    """Events of ``GET /api/events`` arrive on the queue while the block runs."""
    events: asyncio.Queue[Event] = asyncio.Queue()
    headers = {"Last-Event-ID": str(last_event_id)} if last_event_id is not None else {}
    opened = asyncio.Event()

    async def reader() -> None:
        async with httpx.AsyncClient(base_url=base_url, timeout=30) as client:
            # as the dashboard does: a single-use ticket in the URL, never the token
            ticket = await client.post(
                "/api/events/ticket", headers={"Authorization": f"Bearer {access_token}"}
            )
            assert ticket.status_code == 200, ticket.text
            url = f"/api/events?ticket={ticket.json()['ticket']}"
            async with client.stream("GET", url, headers=headers) as response:
                await read(response)

    async def read(response: httpx.Response) -> None:
        assert response.status_code == 200
        opened.set()
        kind, ident, data = "message", None, ""
        async for line in response.aiter_lines():
            if line.startswith("event:"):
                kind = line[6:].strip()
            elif line.startswith("id:"):
                ident = int(line[3:].strip())
            elif line.startswith("data:"):
                data += line[5:].strip()
            elif line == "" and data:
                await events.put(Event(kind, ident, json.loads(data)))
                kind, ident, data = "message", None, ""

    task = asyncio.create_task(reader())
    await asyncio.wait_for(opened.wait(), timeout=10)
    try:
        yield events
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def next_queue_event(events: asyncio.Queue[Event], kind: str) -> Event:
    """The next queue event of ``kind`` (other events are skipped); fails after 10 s."""
    while True:
        event = await asyncio.wait_for(events.get(), timeout=10)
        if event.kind == "queue" and event.data["kind"] == kind:
            return event


async def test_a_submission_reaches_the_stream(base_url: str) -> None:
    async with httpx.AsyncClient(base_url=base_url) as client:
        admin = await token(client, "admin", ADMIN_PASSWORD)
        async with stream(base_url, admin) as events:
            r = await client.post(
                "/api/deliveries",
                json={"from_room": "room2", "to_room": "room1", "due_in_s": 600},
                headers={"Authorization": f"Bearer {admin}"},
            )
            event = await next_queue_event(events, "submitted")
    assert event.data["delivery_id"] == r.json()["id"] and event.id is not None


async def test_reconnecting_with_last_event_id_replays_what_was_missed(base_url: str) -> None:
    async with httpx.AsyncClient(base_url=base_url) as client:
        admin = await token(client, "admin", ADMIN_PASSWORD)
        auth = {"Authorization": f"Bearer {admin}"}
        body = {"from_room": "room2", "to_room": "room1", "due_in_s": 600}
        async with stream(base_url, admin) as events:
            await client.post("/api/deliveries", json=body, headers=auth)
            seen = await next_queue_event(events, "planned")
        # while disconnected: another delivery and a feedback
        missed = (await client.post("/api/deliveries", json=body, headers=auth)).json()
        await client.post(
            f"/api/deliveries/{missed['id']}/feedback", json={"kind": "minor"}, headers=auth
        )
        async with stream(base_url, admin, last_event_id=seen.id) as events:
            replayed = [await next_queue_event(events, "submitted")]
            replayed.append(await next_queue_event(events, "feedback"))
    assert [e.data["delivery_id"] for e in replayed] == [missed["id"], missed["id"]]
    assert all(e.id is not None and seen.id is not None and e.id > seen.id for e in replayed)


async def test_notices_go_to_their_user_only_and_notes_never_travel(base_url: str) -> None:
    async with httpx.AsyncClient(base_url=base_url) as client:
        admin = await token(client, "admin", ADMIN_PASSWORD)
        auth = {"Authorization": f"Bearer {admin}"}
        for name in ("alice", "bob"):
            r = await client.post(
                "/api/users",
                json={"username": name, "password": f"{name}-password"},
                headers=auth,
            )
            assert r.status_code == 201
        alice = await token(client, "alice", "alice-password")
        bob = await token(client, "bob", "bob-password")
        async with stream(base_url, alice) as alice_events, stream(base_url, bob) as bob_events:
            await client.post(
                "/api/deliveries",
                json={
                    "command": "fetch_tea",
                    "from_room": "room2",
                    "to_room": "room1",
                    "due_in_s": 600,
                    "note": "secret recipe",
                },
                headers={"Authorization": f"Bearer {alice}"},
            )
            await client.post(
                "/api/deliveries",
                json={"from_room": "room3", "to_room": "room1", "due_in_s": 600},
                headers={"Authorization": f"Bearer {alice}"},
            )
            notice = None
            while notice is None:
                e = await asyncio.wait_for(alice_events.get(), timeout=10)
                notice = e if e.kind == "notice" else None
            bob_seen: list[Event] = []
            # bob's stream carries the second submission after everything about the first
            while not (
                bob_seen and bob_seen[-1].kind == "queue" and bob_seen[-1].data["kind"] == "planned"
            ):
                bob_seen.append(await asyncio.wait_for(bob_events.get(), timeout=10))
    assert notice.data["type"] == "needs_input"
    assert [e.kind for e in bob_seen if e.kind == "notice"] == []
    assert "secret recipe" not in json.dumps([e.data for e in bob_seen])


async def test_the_stream_needs_a_token(base_url: str) -> None:
    async with httpx.AsyncClient(base_url=base_url) as client:
        assert (await client.get("/api/events")).status_code == 401
        assert (await client.get("/api/events?ticket=nope")).status_code == 401
        admin = await token(client, "admin", ADMIN_PASSWORD)
        # a bearer token in the URL is not taken: tokens never go where logs can see them
        assert (await client.get(f"/api/events?access_token={admin}")).status_code == 401
