"""Benchmark: how /healthz answers while a flood of wrong sign-ins hits the service.

Run: ``.venv/bin/python bench/sign_in_flood.py [--flood 60] [--rounds 3]``

Starts ``errand serve`` (SQLite, its robot worker running at real time) on 127.0.0.1,
then, per round, sends ``--flood`` concurrent sign-ins with wrong passwords, each from
its own loopback address (127.0.1.x), while a watcher from 127.0.0.2 asks ``/healthz``
every 50 ms.  The baseline is the same watcher with no flood, measured in the same run.
It prints the latencies of /healthz idle and under the flood, their ratio, the answers
the flood got (401 checked and refused, 429 throttled) and how many were 5xx.  The last
line of stdout is JSON with the figures.  Every loop is bounded in time.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]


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


def client(base: str, source: str) -> httpx.AsyncClient:
    transport = httpx.AsyncHTTPTransport(local_address=source)
    return httpx.AsyncClient(base_url=base, transport=transport, timeout=60)


async def watch(base: str, stop: asyncio.Event, seconds: float) -> list[float]:
    """/healthz latencies (s), one request every 50 ms until ``stop`` or ``seconds``."""
    latencies: list[float] = []
    deadline = time.monotonic() + seconds
    async with client(base, "127.0.0.2") as c:
        while not stop.is_set() and time.monotonic() < deadline:
            started = time.perf_counter()
            r = await c.get("/healthz")
            latencies.append(time.perf_counter() - started)
            if r.status_code != 200:
                raise RuntimeError(f"/healthz answered {r.status_code}")
            await asyncio.sleep(0.05)
    return latencies


async def flood(base: str, n: int, round_: int) -> Counter[int]:
    async def guess(i: int) -> int:
        async with client(base, f"127.0.1.{10 + i}") as c:
            r = await c.post(
                "/api/auth/token",
                data={"username": f"nobody{round_}x{i}", "password": "Spring2026!!"},
            )
            return r.status_code

    return Counter(await asyncio.gather(*(guess(i) for i in range(n))))


async def run(base: str, n: int, rounds: int) -> dict[str, object]:
    idle = await watch(base, asyncio.Event(), 3.0)
    loaded: list[float] = []
    answers: Counter[int] = Counter()
    flood_s: list[float] = []
    for round_ in range(rounds):
        stop = asyncio.Event()
        watcher = asyncio.create_task(watch(base, stop, 60.0))
        await asyncio.sleep(0.2)
        started = time.perf_counter()
        answers += await flood(base, n, round_)
        flood_s.append(time.perf_counter() - started)
        stop.set()
        loaded += await watcher
        await asyncio.sleep(16)  # the per-address counts of the last round fade (1+2+4+8 s)

    def ms(values: list[float], q: float) -> float:
        ordered = sorted(values)
        return round(1000 * ordered[min(len(ordered) - 1, int(q / 100 * len(ordered)))], 1)

    return {
        "flood": n,
        "rounds": rounds,
        "healthz_idle_p50_ms": ms(idle, 50),
        "healthz_idle_max_ms": round(1000 * max(idle), 1),
        "healthz_flood_p50_ms": ms(loaded, 50),
        "healthz_flood_p99_ms": ms(loaded, 99),
        "healthz_flood_max_ms": round(1000 * max(loaded), 1),
        "flood_max_over_idle_p50": round(max(loaded) / statistics.median(idle), 1),
        "flood_seconds": [round(s, 2) for s in flood_s],
        "answers": {str(k): v for k, v in sorted(answers.items())},
        "server_errors": sum(v for k, v in answers.items() if k >= 500),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flood", type=int, default=60, help="concurrent wrong sign-ins")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        port = free_port()
        env = {
            **os.environ,
            "ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{Path(folder) / 'errand.db'}",
            "ERRAND_ADMIN_PASSWORD": "bench-admin-password",
            "ERRAND_SIM_SPEED": "1",
            "ERRAND_PORT": str(port),
            "ERRAND_LOG_LEVEL": "WARNING",
        }
        cli = [sys.executable, "-m", "app.cli"]
        subprocess.run([*cli, "db", "upgrade"], env=env, cwd=ROOT, check=True, capture_output=True)
        server = subprocess.Popen(
            [*cli, "serve"], env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        try:
            base = f"http://127.0.0.1:{port}"
            wait_healthy(f"{base}/healthz")
            figures = asyncio.run(run(base, args.flood, args.rounds))
        finally:
            server.terminate()
            server.wait(timeout=20)
    print(
        f"/healthz idle: p50 {figures['healthz_idle_p50_ms']} ms; under {args.flood} concurrent "
        f"wrong sign-ins: p50 {figures['healthz_flood_p50_ms']} ms, p99 "
        f"{figures['healthz_flood_p99_ms']} ms, max {figures['healthz_flood_max_ms']} ms "
        f"({figures['flood_max_over_idle_p50']}x the idle median)"
    )
    print(f"answers to the flood: {figures['answers']}; 5xx: {figures['server_errors']}")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
