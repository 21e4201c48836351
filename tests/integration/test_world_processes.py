"""One office for every robot process: ``errand world``, two workers, two APIs, on PostgreSQL.

Real processes: the world owns the two-robot office, each worker drives one robot in
it over WebSocket, the API processes run no robot and show the world's.  Thirty
deliveries go in through both APIs while the test kills a worker (kill -9), then the
world (kill -9, restarted), and stalls a worker (SIGSTOP).  Every wait is on a
condition with a bounded deadline.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import signal
from collections import Counter
from collections.abc import AsyncIterator, Awaitable, Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import select

from app.db.engine import Database
from app.db.tables import DeliveryEventRow
from app.robot.khepera import KHEPERA_II
from app.world.remote import WorldObserver
from tests.integration.test_scale_out import (
    ADMIN,
    PAIRS,
    Processes,
    active_on,
    free_port,
    healthy,
    terminal_events,
    wait_all_terminal,
)

pytestmark = [
    pytest.mark.postgres,
    pytest.mark.slow,
    pytest.mark.parametrize("backend", ["postgres"], indirect=True),
]

DEADLINE_S = 0.3
DELIVERIES = 30
ROBOTS = ("r1", "r2")
TOKEN = "world-processes-test-token"


class World:
    """What the test's own observer has seen of the world process."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.latest: dict[str, Any] | None = None
        self.min_distance = math.inf
        self.changed = asyncio.Event()

    def on_observation(self, observation: dict[str, Any]) -> None:
        self.latest = observation
        if observation["min_distance"] is not None:
            self.min_distance = min(self.min_distance, observation["min_distance"])
        self.changed.set()

    async def until(
        self, what: str, condition: Callable[[dict[str, Any]], bool], seconds: float
    ) -> dict[str, Any]:
        """The first observation meeting ``condition``, within ``seconds``."""
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        while True:
            if self.latest is not None and condition(self.latest):
                return self.latest
            left = end - loop.time()
            if left <= 0:
                raise AssertionError(f"world: {what} not within {seconds} s: {self.latest}")
            self.changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.changed.wait(), timeout=left)


@contextlib.asynccontextmanager
async def observing(url: str) -> AsyncIterator[World]:
    world = World(url)
    observer = WorldObserver(url, world.on_observation, token=TOKEN, retry_s=0.1)
    stop = asyncio.Event()
    task = asyncio.create_task(observer.run(stop))
    try:
        yield world
    finally:
        stop.set()
        await asyncio.wait_for(task, timeout=10)


@pytest.fixture
def procs(database_url: str, tmp_path: Path) -> Iterator[Processes]:
    processes = Processes(database_url, tmp_path)
    try:
        yield processes
    finally:
        processes.stop_all()


async def until(what: str, check: Callable[[], Awaitable[bool]], seconds: float) -> None:
    for _ in range(int(seconds * 10)):  # bounded
        if await check():
            return
        await asyncio.sleep(0.1)
    raise AssertionError(f"{what} not within {seconds} s")


async def events_of(db: Database, ids: list[int]) -> list[DeliveryEventRow]:
    async with db.read_session() as session:
        return list(
            await session.scalars(
                select(DeliveryEventRow).where(DeliveryEventRow.delivery_id.in_(ids))
            )
        )


def connected(robot: str) -> Callable[[dict[str, Any]], bool]:
    return lambda o: o["robots"][robot]["controller"] is not None


def xy(observation: dict[str, Any], robot: str) -> tuple[float, float]:
    x, y, _ = observation["robots"][robot]["pose"]
    return float(x), float(y)


@pytest.mark.timeout(900)
async def test_one_world_two_workers_two_apis_thirty_deliveries_through_kills_and_a_stall(
    procs: Processes, db: Database
) -> None:
    url = f"ws://127.0.0.1:{free_port()}"
    shared = {
        "ERRAND_WORLD": "office-two-robots",
        "ERRAND_WORLD_URL": url,
        "ERRAND_WORLD_TOKEN": TOKEN,
        "ERRAND_SIM_SPEED": "0",
        "ERRAND_WORLD_TICK_DEADLINE_S": str(DEADLINE_S),
        "ERRAND_PLANNER_LEASE_S": "3",
    }
    world_proc = procs.start("world", ["world"], **shared)
    a, b = api(procs, "api-a", shared), api(procs, "api-b", shared)
    await healthy(a)
    await healthy(b)
    workers = {r: procs.worker(r, **shared) for r in ROBOTS}
    members = await add_members(a, [f"m{i}" for i in range(4)])

    async with observing(url) as world:
        await world.until("both controllers", lambda o: all(connected(r)(o) for r in ROBOTS), 60)

        async def submit(i: int) -> int:
            src, dst = PAIRS[i % len(PAIRS)]
            async with httpx.AsyncClient(base_url=a if i % 2 else b, timeout=30) as client:
                r = await client.post(
                    "/api/deliveries",
                    json={"from_room": src, "to_room": dst, "due_in_s": 3600},
                    headers=members[f"m{i % 4}"],
                )
            assert r.status_code == 201, r.text
            return int(r.json()["id"])

        ids = [await submit(i) for i in range(DELIVERIES)]

        # Both API processes show the same two robots, from the world.
        for base in (a, b):
            async with httpx.AsyncClient(base_url=base, timeout=30) as client:
                shown = (await client.get("/api/robots", headers=members["m0"])).json()
            assert sorted(r["id"] for r in shown["data"]) == list(ROBOTS)

        # --- kill -9 a worker mid-delivery ------------------------------------------------
        victim: int | None = None

        async def r1_mid_delivery() -> bool:
            nonlocal victim
            victim = await active_on(db, "r1")
            if victim is None:
                return False
            return any(e.kind == "module_done" for e in await events_of(db, [victim]))

        await until("r1 mid-delivery", r1_mid_delivery, 120)
        assert victim is not None
        workers["r1"].send_signal(signal.SIGKILL)
        workers["r1"].wait(timeout=10)
        gone = await world.until("r1's controller gone", lambda o: not connected("r1")(o), 30)
        still, ticks = xy(gone, "r1"), gone["ticks"]
        later = await world.until("r2 going on", lambda o: o["ticks"] >= ticks + 150, 60)
        assert math.dist(xy(later, "r1"), still) < 1.0  # r1 holds still
        assert math.dist(xy(later, "r2"), xy(gone, "r2")) > 10.0  # r2 drives on

        async def taken_over() -> bool:
            return any(
                e.kind == "taken_over" and e.robot_id == "r2"
                for e in await events_of(db, [victim or 0])
            )

        await until("r2 takes r1's delivery over after its lease", taken_over, 180)
        workers["r1"] = procs.worker("r1", **shared)
        await world.until("r1 back", connected("r1"), 60)

        # --- kill -9 the world mid-delivery, restart it -----------------------------------
        async def both_busy() -> bool:
            return all([await active_on(db, r) is not None for r in ROBOTS])

        await until("both robots busy", both_busy, 120)
        before = await world.until("a tick with both busy", lambda o: True, 5)
        world_proc.send_signal(signal.SIGKILL)
        world_proc.wait(timeout=10)
        world_proc = procs.start("world", ["world"], **shared)
        resumed = await world.until(
            "the world back, both robots driving in it",
            lambda o: (
                o["instance"] != before["instance"]
                and o["ticks"] > 0
                and all(connected(r)(o) for r in ROBOTS)
            ),
            90,
        )
        # resumed from its checkpoint (at most one checkpoint interval back), not the start
        assert resumed["step"] - resumed["ticks"] >= max(1, before["step"] - 250)

        # --- SIGSTOP one controller: the other's ticks go on ------------------------------
        # both robots busy, so the one that is not stopped has ticks to run
        await until("r2 busy", lambda: _is_active(db, "r2"), 120)
        await until("r1 busy", lambda: _is_active(db, "r1"), 120)
        now = resumed["instance"]
        await world.until(
            "r2 driving",
            lambda o: o["instance"] == now and o["robots"]["r2"]["controller"] == "engaged",
            30,
        )
        workers["r2"].send_signal(signal.SIGSTOP)
        try:
            first = await world.until("a tick after the stall", lambda o: True, 5)
            start = await world.until("r1 on", lambda o: o["ticks"] >= first["ticks"] + 2, 30)
            end = await world.until(
                "r1's ticks during the stall", lambda o: o["ticks"] >= start["ticks"] + 20, 30
            )
            # r2 is waited for one deadline at most, then not until it answers again: over
            # twenty of r1's ticks the world waited it out once at most (its own count)
            assert end["robots"]["r2"]["late"] - start["robots"]["r2"]["late"] <= 1
            assert connected("r2")(end)  # stalled, not gone
            assert math.dist(xy(end, "r2"), xy(start, "r2")) < 1.0  # r2 holds still
            assert math.dist(xy(end, "r1"), xy(start, "r1")) > 10.0  # r1 drives on
        finally:
            workers["r2"].send_signal(signal.SIGCONT)

        statuses = await wait_all_terminal(db, ids, seconds=600)
        final = world.latest
    events = await events_of(db, ids)
    # Every delivery ends, once. With doorways reserved one robot at a time (the world's
    # fleet grants them; the commands carry the requests) 30 of 30 were done in each of
    # three runs; before reservations 27-30. The robots' own stuck limit can still fail
    # one in a shared office (a robot pressed against the other past max_attempts
    # retries: behaviour, not this deployment), so a failure must say why, and at most
    # three fail: the floor measured before reservations, not a hope of three runs.
    assert statuses["done"] + statuses["failed"] == DELIVERIES, statuses
    assert statuses["done"] >= DELIVERIES - 3, statuses
    assert all(e.data.get("reason") for e in events if e.kind == "failed"), statuses
    assert set((await terminal_events(db, ids)).values()) == {1}  # nothing finished twice
    workers_seen = Counter(e.robot_id for e in events if e.kind == "module_done")
    assert set(workers_seen) == set(ROBOTS), workers_seen  # both robots worked
    assert min(workers_seen.values()) >= 5, workers_seen
    assert final is not None and final["min_distance"] is not None
    least = min(world.min_distance, final["min_distance"])
    print(
        f"\nclosest approach {least:.1f} mm; module_done by robot {dict(workers_seen)}; "
        f"{dict(statuses)}"
    )
    assert least >= 2 * KHEPERA_II.radius - 1.0, least  # the robots never overlapped


async def _is_active(db: Database, robot: str) -> bool:
    return await active_on(db, robot) is not None


async def add_members(base: str, names: list[str]) -> dict[str, dict[str, str]]:
    """Members signed in (generous timeouts: password hashing is slow on a busy machine)."""
    async with httpx.AsyncClient(base_url=base, timeout=60) as client:

        async def token(name: str, password: str) -> dict[str, str]:
            r = await client.post("/api/auth/token", data={"username": name, "password": password})
            r.raise_for_status()
            return {"Authorization": f"Bearer {r.json()['access_token']}"}

        admin = await token("admin", ADMIN)
        out = {}
        for name in names:
            password = f"{name}-world-test-pass"
            r = await client.post(
                "/api/users", json={"username": name, "password": password}, headers=admin
            )
            r.raise_for_status()
            out[name] = await token(name, password)
        return out


def api(procs: Processes, name: str, env: dict[str, str]) -> str:
    """An API process with the world's URL: it runs no robot and shows the world's."""
    port = free_port()
    procs.start(name, ["serve", "--port", str(port)], ERRAND_RUN_WORKER="false", **env)
    return f"http://127.0.0.1:{port}"
