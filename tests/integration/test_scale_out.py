"""Several API processes and robot workers over one PostgreSQL, as real processes.

Each worker process owns its robot and its own copy of the simulated office; the
database is the only thing they share (see docs/DEPLOY.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
from collections import Counter, defaultdict
from collections.abc import AsyncIterator, Iterator
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select, text

from app.db.engine import Database
from app.db.tables import DeliveryEventRow, DeliveryRow

pytestmark = [
    pytest.mark.postgres,
    pytest.mark.parametrize("backend", ["postgres"], indirect=True),
]

ADMIN = "scale-admin-password"
PAIRS = [("room2", "room1"), ("room3", "room4"), ("room1", "room3"), ("room4", "room2")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Processes:
    """Starts ``errand`` processes against one database and always stops them."""

    def __init__(self, url: str, logs: Path) -> None:
        self.url = url
        self.logs = logs
        self.running: list[subprocess.Popen[bytes]] = []

    def env(self, **extra: str) -> dict[str, str]:
        return {
            **os.environ,
            "ERRAND_DATABASE_URL": self.url,
            "ERRAND_ADMIN_PASSWORD": ADMIN,
            "ERRAND_LOG_LEVEL": "INFO",
            # the load tests submit thousands per member: the open limit is not under test
            "ERRAND_MAX_OPEN_PER_USER": "1000000",
            **extra,
        }

    def start(self, name: str, args: list[str], **env: str) -> subprocess.Popen[bytes]:
        with (self.logs / f"{name}.log").open("ab") as log:
            process = subprocess.Popen(
                [sys.executable, "-m", "app.cli", *args],
                env=self.env(**env),
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        self.running.append(process)
        return process

    def api(self, name: str) -> str:
        port = free_port()
        self.start(name, ["serve", "--port", str(port)], ERRAND_RUN_WORKER="false")
        return f"http://127.0.0.1:{port}"

    def worker(self, robot: str, **env: str) -> subprocess.Popen[bytes]:
        return self.start(robot, ["worker", "--robot", robot], **{"ERRAND_SIM_SPEED": "0", **env})

    def stop_all(self) -> None:
        for p in self.running:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.running:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.fixture
def procs(database_url: str, tmp_path: Path) -> Iterator[Processes]:
    processes = Processes(database_url, tmp_path)
    try:
        yield processes
    finally:
        processes.stop_all()


async def healthy(base: str) -> None:
    async with httpx.AsyncClient(base_url=base, timeout=5) as client:
        for _ in range(300):  # bounded: 30 s
            with contextlib.suppress(httpx.TransportError):
                if (await client.get("/healthz")).status_code == 200:
                    return
            await asyncio.sleep(0.1)
    raise AssertionError(f"{base} did not come up")


async def sign_in(base: str, name: str, password: str) -> dict[str, str]:
    async with httpx.AsyncClient(base_url=base) as client:
        r = await client.post("/api/auth/token", data={"username": name, "password": password})
        r.raise_for_status()
        return {"Authorization": f"Bearer {r.json()['access_token']}"}


async def add_members(base: str, names: list[str]) -> dict[str, dict[str, str]]:
    admin = await sign_in(base, "admin", ADMIN)
    async with httpx.AsyncClient(base_url=base) as client:
        for name in names:
            r = await client.post(
                "/api/users",
                json={"username": name, "password": f"{name}-scale-out-pass"},
                headers=admin,
            )
            r.raise_for_status()
    return {name: await sign_in(base, name, f"{name}-scale-out-pass") for name in names}


@contextlib.asynccontextmanager
async def sse(
    base: str, headers: dict[str, str]
) -> AsyncIterator[asyncio.Queue[dict[str, object]]]:
    events: asyncio.Queue[dict[str, object]] = asyncio.Queue()
    opened = asyncio.Event()

    async def reader() -> None:
        async with httpx.AsyncClient(base_url=base, timeout=60) as client:
            ticket = await client.post("/api/events/ticket", headers=headers)
            ticket.raise_for_status()
            url = f"/api/events?ticket={ticket.json()['ticket']}"
            async with client.stream("GET", url) as response:
                await read(response)

    async def read(response: httpx.Response) -> None:
        if response.status_code == 200:
            opened.set()
            kind = ""
            async for line in response.aiter_lines():
                if line.startswith("event:"):
                    kind = line[6:].strip()
                elif line.startswith("data:") and kind == "queue":
                    await events.put(json.loads(line[5:]))

    task = asyncio.create_task(reader())
    await asyncio.wait_for(opened.wait(), timeout=10)
    try:
        yield events
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


async def test_a_change_in_one_api_process_reaches_the_stream_of_another(
    procs: Processes,
) -> None:
    a, b = procs.api("api-a"), procs.api("api-b")
    await healthy(a)
    await healthy(b)
    members = await add_members(a, ["alice"])
    async with sse(a, members["alice"]) as events, httpx.AsyncClient(base_url=b) as client:
        r = await client.post(
            "/api/deliveries",
            json={"from_room": "room2", "to_room": "room1", "due_in_s": 600},
            headers=members["alice"],
        )
        assert r.status_code == 201
        while True:
            event = await asyncio.wait_for(events.get(), timeout=10)
            if event["kind"] == "submitted":
                break
    assert event["delivery_id"] == r.json()["id"]


@pytest.mark.slow
async def test_fifty_deliveries_through_two_apis_and_two_robots(
    procs: Processes, db: Database
) -> None:
    a, b = procs.api("api-a"), procs.api("api-b")
    await healthy(a)
    await healthy(b)
    members = await add_members(a, [f"m{i}" for i in range(5)])
    procs.worker("r1")
    procs.worker("r2")

    async def submit(i: int) -> int:
        base = a if i % 2 else b
        name = f"m{i % 5}"
        src, dst = PAIRS[i % len(PAIRS)]
        async with httpx.AsyncClient(base_url=base, timeout=30) as client:
            r = await client.post(
                "/api/deliveries",
                json={"from_room": src, "to_room": dst, "due_in_s": 3600},
                headers=members[name],
            )
        assert r.status_code == 201, r.text
        return int(r.json()["id"])

    ids = await asyncio.gather(*(submit(i) for i in range(50)))
    assert len(set(ids)) == 50

    for _ in range(1800):  # bounded: 180 s
        async with db.read_session() as session:
            statuses = Counter(
                await session.scalars(select(DeliveryRow.status).where(DeliveryRow.id.in_(ids)))
            )
        if sum(n for s, n in statuses.items() if s.is_terminal) == 50:
            break
        await asyncio.sleep(0.1)
    assert {s.value: n for s, n in statuses.items()} == {"done": 50}

    async with db.read_session() as session:
        events = list(
            await session.scalars(
                select(DeliveryEventRow).where(DeliveryEventRow.delivery_id.in_(ids))
            )
        )
    done = Counter(e.delivery_id for e in events if e.kind == "done")
    assert set(done.values()) == {1} and len(done) == 50
    # Each delivery is carried by one robot: a robot may give a task back to the queue
    # before its pick-up (several robots share the queue), and another one takes it over
    # from there; from its last hand-back on, one robot does all of its work.
    robots: dict[int, set[str]] = defaultdict(set)
    handed_back = Counter[int]()
    for e in sorted(events, key=lambda e: e.id):
        if e.kind == "released":
            robots[e.delivery_id].clear()
            handed_back[e.delivery_id] += 1
        elif e.kind == "module_done" and e.robot_id:
            robots[e.delivery_id].add(e.robot_id)
    assert all(len(robots[i]) == 1 for i in ids), {i: robots[i] for i in ids}
    assert {r for rs in robots.values() for r in rs} == {"r1", "r2"}  # both worked
    print(f"\n{sum(handed_back.values())} hand-backs over {len(handed_back)} deliveries")


async def submit_direct(base: str, headers: dict[str, str], n: int) -> list[int]:
    async with httpx.AsyncClient(base_url=base, timeout=30) as client:
        ids = []
        for i in range(n):
            src, dst = PAIRS[i % len(PAIRS)]
            r = await client.post(
                "/api/deliveries",
                json={"from_room": src, "to_room": dst, "due_in_s": 3600},
                headers=headers,
            )
            r.raise_for_status()
            ids.append(int(r.json()["id"]))
        return ids


async def wait_all_terminal(db: Database, ids: list[int], seconds: float) -> Counter[str]:
    statuses: Counter[str] = Counter()
    for _ in range(int(seconds * 10)):
        async with db.read_session() as session:
            rows = await session.scalars(select(DeliveryRow.status).where(DeliveryRow.id.in_(ids)))
            statuses = Counter(s.value for s in rows)
        if sum(statuses[s] for s in ("done", "failed", "cancelled")) == len(ids):
            return statuses
        await asyncio.sleep(0.1)
    raise AssertionError(f"not all finished: {statuses}")


async def terminal_events(db: Database, ids: list[int]) -> Counter[int]:
    async with db.read_session() as session:
        events = await session.scalars(
            select(DeliveryEventRow).where(
                DeliveryEventRow.delivery_id.in_(ids),
                DeliveryEventRow.kind.in_(("done", "failed", "cancelled")),
            )
        )
        return Counter(e.delivery_id for e in events if e.delivery_id is not None)


async def active_on(db: Database, robot: str) -> int | None:
    async with db.read_session() as session:
        return await session.scalar(
            select(DeliveryRow.id).where(
                DeliveryRow.robot_id == robot, DeliveryRow.status == "active"
            )
        )


@pytest.mark.slow
async def test_sigkill_three_times_and_expired_leases_are_taken_over(
    procs: Processes, db: Database
) -> None:
    rng = random.Random(7)
    api = procs.api("api")
    await healthy(api)
    members = await add_members(api, ["alice"])
    fast = {"ERRAND_SIM_SPEED": "4", "ERRAND_PLANNER_LEASE_S": "3"}
    r1 = procs.worker("r1", **fast)
    procs.worker("r2", **fast)
    ids = await submit_direct(api, members["alice"], 8)
    victim: int | None = None
    for kill in range(3):
        await asyncio.sleep(rng.uniform(1.0, 4.0))  # a seeded random point in the work
        for _wait in range(300):  # kill only while r1 holds a delivery (bounded: 30 s)
            victim = await active_on(db, "r1")
            if victim is not None:
                break
            await asyncio.sleep(0.1)
        assert victim is not None, "r1 never held a delivery to be killed over"
        r1.send_signal(signal.SIGKILL)
        r1.wait(timeout=10)
        if kill < 2:
            await asyncio.sleep(4.0)  # r1's lease (3 s) runs out; whoever claims first wins
            r1 = procs.worker("r1", **fast)
    # r1 stays dead after the third kill: its task can only finish if r2 takes it over
    # once the lease has run out.
    statuses = await wait_all_terminal(db, ids, seconds=300)
    assert statuses["done"] >= 7, statuses  # a parcel lost in a crash may fail, with reason
    assert set((await terminal_events(db, ids)).values()) == {1}
    async with db.read_session() as session:
        taken = list(
            await session.scalars(
                select(DeliveryEventRow).where(
                    DeliveryEventRow.delivery_id == victim,
                    DeliveryEventRow.kind == "taken_over",
                )
            )
        )
    assert [e.robot_id for e in taken][-1:] == ["r2"], taken
    assert taken[-1].data["previous_robot"] == "r1", taken[-1].data


@pytest.mark.slow
async def test_workers_survive_their_database_sessions_being_terminated(
    procs: Processes, db: Database
) -> None:
    api = procs.api("api")
    await healthy(api)
    members = await add_members(api, ["alice"])
    procs.worker("r1", ERRAND_SIM_SPEED="4")
    procs.worker("r2", ERRAND_SIM_SPEED="4")
    ids = await submit_direct(api, members["alice"], 6)
    for _ in range(2):
        await asyncio.sleep(3.0)
        async with db.engine.connect() as conn:
            killed = (
                await conn.execute(
                    text(
                        "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity "
                        "WHERE datname = current_database() AND pid <> pg_backend_pid() "
                        "AND application_name NOT LIKE 'pytest%'"
                    )
                )
            ).scalar_one()
        assert killed >= 2  # at least the two workers' sessions
    statuses = await wait_all_terminal(db, ids, seconds=240)
    assert statuses == Counter({"done": 6})
    assert set((await terminal_events(db, ids)).values()) == {1}


@pytest.mark.slow
async def test_64_clients_submit_for_30_seconds_while_the_robots_work(
    procs: Processes, db: Database
) -> None:
    a, b = procs.api("api-a"), procs.api("api-b")
    await healthy(a)
    await healthy(b)
    members = await add_members(a, [f"m{i}" for i in range(8)])
    procs.worker("r1", ERRAND_SIM_SPEED="1")
    procs.worker("r2", ERRAND_SIM_SPEED="1")
    statuses: Counter[int] = Counter()
    latencies: list[float] = []
    loop = asyncio.get_running_loop()
    stop_at = loop.time() + 30.0

    async def client(i: int) -> None:
        base = a if i % 2 else b
        src, dst = PAIRS[i % len(PAIRS)]
        async with httpx.AsyncClient(base_url=base, timeout=30) as http:
            while loop.time() < stop_at:  # bounded by the 30 s window
                t0 = loop.time()
                r = await http.post(
                    "/api/deliveries",
                    json={"from_room": src, "to_room": dst, "due_in_s": 3600},
                    headers=members[f"m{i % 8}"],
                )
                latencies.append(loop.time() - t0)
                statuses[r.status_code] += 1

    await asyncio.gather(*(client(i) for i in range(64)))
    async with db.read_session() as session:
        rows = await session.scalar(select(func.count()).select_from(DeliveryRow))
    latencies.sort()
    p99 = latencies[int(0.99 * (len(latencies) - 1))]
    print(f"\n64 clients, 30 s: {dict(statuses)}, p99 {p99 * 1000:.0f} ms, rows {rows}")
    assert not [code for code in statuses if code >= 500]
    assert statuses[201] == rows and rows > 0
