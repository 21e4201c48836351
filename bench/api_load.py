"""Benchmark: the API under load with the robot running, against a bare FastAPI endpoint.

Run: ``.venv/bin/python bench/api_load.py [--clients 64] [--seconds 10]``

In the same run it starts, on 127.0.0.1:
* the service (`errand serve`, SQLite, the robot worker running at real time), and
* a bare FastAPI app (``bench/bare_echo.py``) that answers the same JSON without work,
then drives each with ``--clients`` concurrent clients for ``--seconds`` per phase:
``POST /api/deliveries`` (members submitting), then ``GET /api/queue`` with at least
1,000 open items.  It prints requests per second, p50 and p99 latency, the ratio to the
bare endpoint, and checks that the number of 201 answers equals the rows stored.  The
last line of stdout is JSON with the figures.  Every loop is bounded in time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
PAIRS = [("room2", "room1"), ("room3", "room4"), ("room1", "room3"), ("room4", "room2")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_healthy(url: str, seconds: float = 60) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            if httpx.get(url, timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    raise RuntimeError(f"{url} did not come up in {seconds} s")


@dataclass
class Phase:
    name: str
    count: int
    status: dict[int, int]
    latencies: list[float]
    seconds: float

    @property
    def rps(self) -> float:
        return self.count / self.seconds

    def pct(self, q: float) -> float:
        ordered = sorted(self.latencies)
        return ordered[min(len(ordered) - 1, int(q * len(ordered)))] * 1000 if ordered else 0.0

    def row(self) -> str:
        return (
            f"{self.name:<34} {self.rps:8.0f} req/s   p50 {self.pct(0.5):6.1f} ms   "
            f"p99 {self.pct(0.99):6.1f} ms   {dict(sorted(self.status.items()))}"
        )


async def drive(
    name: str,
    base: str,
    clients: int,
    seconds: float,
    request: Callable[[httpx.AsyncClient, int], object],
) -> Phase:
    status: dict[int, int] = {}
    latencies: list[float] = []
    # One connection per client, as 64 separate users would have (a single shared httpx
    # pool serialises badly at this concurrency and would measure itself).  The clients
    # are made before the clock starts: making one takes the load generator ~20 ms of
    # CPU, which would otherwise stall the first requests and count against the server.
    pool = [httpx.AsyncClient(base_url=base, timeout=30) for _ in range(clients)]

    async def one_client(i: int, client: httpx.AsyncClient) -> None:
        n = 0
        while time.monotonic() < stop_at:
            t0 = time.perf_counter()
            response = await request(client, i * 1_000_000 + n)  # type: ignore[misc]
            latencies.append(time.perf_counter() - t0)
            status[response.status_code] = status.get(response.status_code, 0) + 1
            n += 1

    try:
        started = time.monotonic()
        stop_at = started + seconds
        await asyncio.gather(*(one_client(i, c) for i, c in enumerate(pool)))
        elapsed = time.monotonic() - started
    finally:
        await asyncio.gather(*(c.aclose() for c in pool))
    return Phase(name, len(latencies), status, latencies, elapsed)


def count_rows(db_file: Path) -> int:
    with sqlite3.connect(db_file) as conn:
        return int(conn.execute("SELECT count(*) FROM deliveries").fetchone()[0])


def start(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("ab") as handle:
        return subprocess.Popen(cmd, env=env, stdout=handle, stderr=subprocess.STDOUT, cwd=ROOT)


def stop(process: subprocess.Popen[bytes]) -> None:
    process.terminate()
    try:
        process.wait(timeout=20)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=10)


async def run(clients: int, seconds: float, workdir: Path) -> dict[str, object]:
    db_file = workdir / "load.db"
    url = f"sqlite+aiosqlite:///{db_file}"
    env = {
        **os.environ,
        "ERRAND_DATABASE_URL": url,
        "ERRAND_ADMIN_PASSWORD": "bench-admin-password",
        "ERRAND_SIM_SPEED": "1",
        "ERRAND_LOG_LEVEL": "WARNING",
        # 8 members submit thousands: the per-member open limit is not what is measured
        "ERRAND_MAX_OPEN_PER_USER": "1000000",
    }
    await asyncio.to_thread(
        subprocess.run,
        [sys.executable, "-m", "app.cli", "db", "upgrade"],
        env=env,
        check=True,
        cwd=ROOT,
        capture_output=True,
    )
    port, bare_port = free_port(), free_port()
    service = start(
        [sys.executable, "-m", "app.cli", "serve", "--port", str(port)], env, workdir / "serve.log"
    )
    bare = start(
        [sys.executable, str(ROOT / "bench" / "bare_echo.py"), str(bare_port)],
        env,
        workdir / "bare.log",
    )
    base, bare_base = f"http://127.0.0.1:{port}", f"http://127.0.0.1:{bare_port}"
    try:
        wait_healthy(f"{base}/healthz")
        wait_healthy(f"{bare_base}/healthz")
        async with httpx.AsyncClient(base_url=base, timeout=30) as c:
            r = await c.post(
                "/api/auth/token", data={"username": "admin", "password": "bench-admin-password"}
            )
            admin = {"Authorization": f"Bearer {r.json()['access_token']}"}
            tokens = []
            for k in range(8):
                name = f"member{k}"
                await c.post(
                    "/api/users", json={"username": name, "password": f"{name}-pw-1"}, headers=admin
                )
                r = await c.post(
                    "/api/auth/token", data={"username": name, "password": f"{name}-pw-1"}
                )
                tokens.append({"Authorization": f"Bearer {r.json()['access_token']}"})

        def body(n: int) -> dict[str, object]:
            a, b = PAIRS[n % len(PAIRS)]
            return {"from_room": a, "to_room": b, "due_in_s": 3600, "note": f"parcel {n}"}

        async def post_delivery(client: httpx.AsyncClient, n: int) -> httpx.Response:
            return await client.post("/api/deliveries", json=body(n), headers=tokens[n % 8])

        async def post_bare(client: httpx.AsyncClient, n: int) -> httpx.Response:
            return await client.post("/echo", json=body(n), headers=tokens[n % 8])

        submit = await drive("POST /api/deliveries", base, clients, seconds, post_delivery)
        rows = count_rows(db_file)
        bare_submit = await drive("bare POST /echo", bare_base, clients, seconds, post_bare)

        # at least 1,000 open items for the queue phase
        async with httpx.AsyncClient(base_url=base, timeout=30) as c:
            open_items = (await c.get("/api/queue", headers=tokens[0])).json()["count"]
            n = 10_000_000
            while open_items < 1000:
                await c.post("/api/deliveries", json=body(n), headers=tokens[n % 8])
                open_items += 1
                n += 1
            queue_json = (await c.get("/api/queue", headers=tokens[0])).content
        async with httpx.AsyncClient(base_url=bare_base, timeout=30) as c:
            await c.put("/queue", content=queue_json, headers={"content-type": "application/json"})

        async def get_queue(client: httpx.AsyncClient, n: int) -> httpx.Response:
            return await client.get("/api/queue", headers=tokens[n % 8])

        async def get_bare_queue(client: httpx.AsyncClient, n: int) -> httpx.Response:
            return await client.get("/queue", headers=tokens[n % 8])

        queue = await drive("GET /api/queue (>=1000 open)", base, clients, seconds, get_queue)
        bare_queue = await drive("bare GET /queue", bare_base, clients, seconds, get_bare_queue)
    finally:
        stop(service)
        stop(bare)

    created = submit.status.get(201, 0)
    print(f"{clients} clients, {seconds:.0f} s per phase, the robot running at real time")
    for phase in (submit, bare_submit, queue, bare_queue):
        print(phase.row())
    submit_ratio = submit.rps / bare_submit.rps
    queue_ratio = queue.rps / bare_queue.rps
    print(f"submit rate / bare: {submit_ratio:.2f}    queue rate / bare: {queue_ratio:.2f}")
    print(f"201 answers: {created}, rows stored after the submit phase: {rows}")
    print(f"open items during the queue phase: {open_items} ({len(queue_json):,} bytes an answer)")
    server_errors = sum(v for k, v in (submit.status | queue.status).items() if k >= 500)
    return {
        "bench": "api_load",
        "clients": clients,
        "seconds": seconds,
        "submit_rps": round(submit.rps, 1),
        "submit_p50_ms": round(submit.pct(0.5), 2),
        "submit_p99_ms": round(submit.pct(0.99), 2),
        "bare_submit_rps": round(bare_submit.rps, 1),
        "submit_ratio": round(submit_ratio, 3),
        "queue_rps": round(queue.rps, 1),
        "queue_p50_ms": round(queue.pct(0.5), 2),
        "queue_p99_ms": round(queue.pct(0.99), 2),
        "bare_queue_rps": round(bare_queue.rps, 1),
        "queue_ratio": round(queue_ratio, 3),
        "queue_open_items": open_items,
        "queue_answer_bytes": len(queue_json),
        "created_201": created,
        "rows": rows,
        "rows_match_201": rows == created,
        "server_errors": server_errors,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="errand-load-") as tmp:
        figures = asyncio.run(run(args.clients, args.seconds, Path(tmp)))
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
