"""The sign-in flood, the live feed and proxy headers against a running ``errand serve``.

One server process (its robot worker included) on 127.0.0.1 and a fresh SQLite file.
Clients pick their source address in 127.0.0.0/8 (all of it is loopback on Linux), so
"many addresses" is real without leaving the machine.  Every wait is bounded.
"""

from __future__ import annotations

import asyncio
import os
import secrets
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import uvicorn

from app.cli import uvicorn_options
from app.core.config import Settings
from app.main import create_app

ROOT = Path(__file__).resolve().parents[2]
ADMIN_PASSWORD = "admin-password-for-abuse-tests"


@dataclass
class Serve:
    base_url: str
    log: Path
    db: Path


START_TIMEOUT_S = 60
"""How long the first request may wait in the listening socket's backlog for start-up."""


def _listener() -> socket.socket:
    """A listening socket on a free port of 127.0.0.1, for a server to take over: a
    request made before the server is up waits in its backlog instead of failing."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(64)
    return listener


@pytest.fixture(scope="module")
def serve(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Serve]:
    """``errand serve`` on a socket the test binds and hands over (``--fd``): the first
    request simply waits in the socket's backlog until the service is up, no polling."""
    folder = tmp_path_factory.mktemp("abuse")
    db = folder / "errand.db"
    listener = _listener()
    port = int(listener.getsockname()[1])
    env = {
        **os.environ,
        "ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{db}",
        "ERRAND_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "ERRAND_SIM_SPEED": "1",
    }
    cli = [sys.executable, "-m", "app.cli"]
    subprocess.run([*cli, "db", "upgrade"], env=env, cwd=ROOT, check=True, capture_output=True)
    log = folder / "serve.log"
    with listener, log.open("wb") as out:
        process = subprocess.Popen(
            [*cli, "serve", "--fd", str(listener.fileno())],
            env=env,
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT,
            pass_fds=(listener.fileno(),),
        )
    # Our copy of the socket is closed: if the server dies, the waiting request fails.
    base = f"http://127.0.0.1:{port}"
    try:
        try:
            health = httpx.get(f"{base}/healthz", timeout=START_TIMEOUT_S)
        except httpx.HTTPError as exc:
            pytest.fail(
                f"errand serve did not come up ({exc!r}, exit {process.poll()}):\n"
                f"{log.read_text(errors='replace')}"
            )
        assert health.status_code == 200, log.read_text(errors="replace")
        yield Serve(base, log, db)
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=15)


async def logged_so_far(serve: Serve) -> str:
    """The server's log once every request answered so far is in it.

    The access log line is written after the answer, so a marked request goes last and
    the log is read once its line is there (the log keeps the order of the requests).
    """
    mark = secrets.token_hex(8)
    async with client(serve.base_url) as c:
        assert (await c.get(f"/healthz?mark={mark}")).status_code == 200
    for _ in range(200):  # bounded: 10 s
        text = serve.log.read_text(errors="replace")
        if f"mark={mark}" in text:
            return text
        await asyncio.sleep(0.05)
    raise AssertionError(f"the marked request never reached the log:\n{text[-2000:]}")


def client(base: str, source: str = "127.0.0.1", timeout: float = 30) -> httpx.AsyncClient:
    """A client whose connections leave from ``source`` (an address in 127.0.0.0/8)."""
    transport = httpx.AsyncHTTPTransport(local_address=source)
    return httpx.AsyncClient(base_url=base, transport=transport, timeout=timeout)


async def bearer(c: httpx.AsyncClient, name: str, password: str) -> dict[str, str]:
    r = await c.post("/api/auth/token", data={"username": name, "password": password})
    assert r.status_code == 200, r.text
    return {"Authorization": f"Bearer {r.json()['access_token']}"}


async def add_member(base: str, name: str) -> str:
    password = f"{name}-secret-pass"
    async with client(base) as c:
        admin = await bearer(c, "admin", ADMIN_PASSWORD)
        r = await c.post("/api/users", json={"username": name, "password": password}, headers=admin)
        assert r.status_code == 201, r.text
    return password


@asynccontextmanager
async def feed(base: str, headers: dict[str, str]) -> AsyncIterator[httpx.Response]:
    """An open live feed (through a ticket, as the dashboard opens it)."""
    async with client(base) as c:
        ticket = (await c.post("/api/events/ticket", headers=headers)).json()["ticket"]
        async with c.stream("GET", f"/api/events?ticket={ticket}") as response:
            yield response


async def ends_within(response: httpx.Response, seconds: float) -> int:
    """Read the stream until the server ends it; the lines read.  Fails after ``seconds``."""
    lines = 0

    async def read() -> None:
        nonlocal lines
        async for _line in response.aiter_lines():
            lines += 1

    await asyncio.wait_for(read(), seconds)
    return lines


# ------------------------------------------------------------------- row 1: the flood


async def test_a_sign_in_flood_from_60_addresses_stalls_nothing(serve: Serve) -> None:
    """60 concurrent wrong sign-ins, each from its own address: no 5xx, every refusal a
    429 with Retry-After, /healthz and the queue answer throughout, and the real user
    signs in right after.  (How fast /healthz answers: bench/sign_in_flood.py.)"""
    health: list[int] = []
    done = asyncio.Event()

    async def watch() -> None:
        async with client(serve.base_url, "127.0.0.2") as c:
            while not done.is_set():
                health.append((await c.get("/healthz")).status_code)
                await asyncio.sleep(0.05)

    async def guess(i: int) -> httpx.Response:
        async with client(serve.base_url, f"127.0.1.{10 + i}") as c:
            return await c.post(
                "/api/auth/token", data={"username": f"nobody{i}", "password": "Spring2026!!"}
            )

    watcher = asyncio.create_task(watch())
    answers = await asyncio.gather(*(guess(i) for i in range(60)))
    done.set()
    await asyncio.wait_for(watcher, 30)
    codes = [a.status_code for a in answers]
    assert set(codes) <= {401, 429}, codes
    assert codes.count(401) >= 1
    # at most 32 sign-ins are in progress at once (ERRAND_SIGN_IN_MAX_PENDING): with two
    # password checks at a time, the rest of 60 arriving together are refused at once
    assert codes.count(429) >= 60 - Settings().sign_in.max_pending
    assert all(int(a.headers["retry-after"]) >= 1 for a in answers if a.status_code == 429)
    assert health and set(health) == {200}, health
    async with client(serve.base_url, "127.0.0.3") as c:
        assert (
            await c.get("/api/queue", headers=await bearer(c, "admin", ADMIN_PASSWORD))
        ).status_code == 200


# ------------------------------------------------------- row 4: no secrets in the log


async def test_neither_tokens_nor_tickets_nor_passwords_reach_the_log(serve: Serve) -> None:
    async with client(serve.base_url, "127.0.0.4") as c:
        headers = await bearer(c, "admin", ADMIN_PASSWORD)
        token = headers["Authorization"].removeprefix("Bearer ")
        ticket = (await c.post("/api/events/ticket", headers=headers)).json()["ticket"]
        async with c.stream("GET", f"/api/events?ticket={ticket}") as response:
            assert response.status_code == 200
        # the old way is refused (and redacted in the log all the same)
        refused = await c.get(f"/api/events?access_token={token}")
        assert refused.status_code == 401
        again = await c.get(f"/api/events?ticket={ticket}")
        assert again.status_code == 401  # a ticket works once
    text = await logged_so_far(serve)
    assert "/api/events?ticket=[redacted]" in text
    assert "access_token=[redacted]" in text
    for secret in (token, ticket, ADMIN_PASSWORD):
        assert secret not in text
    assert "with the password from ERRAND_ADMIN_PASSWORD" in text


# ------------------------------------------- row 5: the feed ends with its token


async def test_the_feed_ends_when_its_token_is_signed_out(serve: Serve) -> None:
    async with client(serve.base_url, "127.0.0.5") as c:
        headers = await bearer(c, "admin", ADMIN_PASSWORD)
        async with feed(serve.base_url, headers) as response:
            assert response.status_code == 200
            assert (await c.post("/api/auth/logout", headers=headers)).status_code == 204
            await ends_within(response, 5)


async def test_the_feed_ends_when_its_user_is_deactivated(serve: Serve) -> None:
    password = await add_member(serve.base_url, "dora")
    async with client(serve.base_url, "127.0.0.5") as c:
        headers = await bearer(c, "dora", password)
        async with feed(serve.base_url, headers) as response:
            assert response.status_code == 200
            with sqlite3.connect(serve.db, timeout=30) as conn:
                conn.execute("UPDATE users SET is_active = 0 WHERE username = 'dora'")
            await ends_within(response, 8)  # the token cache trusts an answer for 2 s
        assert (await c.get("/api/me", headers=headers)).status_code == 401


async def test_the_feed_ends_at_once_when_an_operator_disables_its_user(serve: Serve) -> None:
    password = await add_member(serve.base_url, "fay")
    async with client(serve.base_url, "127.0.0.5") as c:
        admin = await bearer(c, "admin", ADMIN_PASSWORD)
        headers = await bearer(c, "fay", password)
        async with feed(serve.base_url, headers) as response:
            assert response.status_code == 200
            r = await c.patch("/api/users/fay", json={"active": False}, headers=admin)
            assert r.status_code == 200 and r.json()["active"] is False
            # the same process forgets the user's tokens: the next recheck (1 s) ends it
            await ends_within(response, 3)
        assert (await c.get("/api/me", headers=headers)).status_code == 401


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_the_feed_ends_when_its_token_expires(database_url: str) -> None:
    settings = Settings(
        database_url=database_url, admin_password=ADMIN_PASSWORD, run_worker=False, token_ttl_s=3
    )
    listener = _listener()
    port = int(listener.getsockname()[1])
    options = {k: v for k, v in uvicorn_options(settings).items() if k != "log_config"}
    server = uvicorn.Server(uvicorn.Config(create_app(settings), **options))
    # the first request waits in the socket's backlog until start-up is done
    task = asyncio.create_task(server.serve(sockets=[listener]))
    try:
        base = f"http://127.0.0.1:{port}"
        async with client(base) as c:
            headers = await bearer(c, "admin", ADMIN_PASSWORD)
            started = time.monotonic()
            async with feed(base, headers) as response:
                assert response.status_code == 200
                await ends_within(response, 10)
            assert time.monotonic() - started >= 2  # it lived until about the expiry
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, 20)
        listener.close()


# ---------------------------------------------- row 10: live feeds per user, capped


async def test_a_user_holds_at_most_five_feeds(serve: Serve) -> None:
    password = await add_member(serve.base_url, "eve")
    async with client(serve.base_url, "127.0.0.6") as c:
        headers = await bearer(c, "eve", password)

        opened: list[httpx.Response] = []
        for _ in range(5):
            ticket = (await c.post("/api/events/ticket", headers=headers)).json()["ticket"]
            r = await c.send(c.build_request("GET", f"/api/events?ticket={ticket}"), stream=True)
            assert r.status_code == 200
            opened.append(r)
        ticket = (await c.post("/api/events/ticket", headers=headers)).json()["ticket"]
        sixth = await c.get(f"/api/events?ticket={ticket}")
        assert sixth.status_code == 429 and sixth.headers["retry-after"] == "5"
        assert "at most 5 live feeds" in sixth.json()["detail"][0]["msg"]
        # others are not affected
        admin = await bearer(c, "admin", ADMIN_PASSWORD)
        async with feed(serve.base_url, admin) as other:
            assert other.status_code == 200
        # closing one gives its place back
        await opened.pop().aclose()
        status = 429
        for _ in range(50):  # bounded: 5 s
            ticket = (await c.post("/api/events/ticket", headers=headers)).json()["ticket"]
            r = await c.send(c.build_request("GET", f"/api/events?ticket={ticket}"), stream=True)
            status = r.status_code
            if status == 200:
                opened.append(r)
                break
            await r.aclose()
            await asyncio.sleep(0.1)
        assert status == 200
        for r in opened:
            await r.aclose()


# ------------------------------------------- row 17: proxy headers only when trusted


async def test_forwarded_for_is_not_trusted_by_default(serve: Serve) -> None:
    async with client(serve.base_url, "127.0.0.7") as c:
        codes = []
        for i in range(22):  # a new forged address each time, to dodge the per-address count
            r = await c.post(
                "/api/auth/token",
                data={"username": f"ghost{i}", "password": "Summer2026!!"},
                headers={"X-Forwarded-For": f"6.6.6.{i}"},
            )
            codes.append(r.status_code)
    # counted against the real peer: the per-address delay starts after 20 failures
    assert codes[:20] == [401] * 20 and codes[21] == 429
    assert "6.6.6." not in await logged_so_far(serve)


@pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
async def test_forwarded_for_is_used_from_a_trusted_proxy(database_url: str) -> None:
    settings = Settings(
        database_url=database_url,
        admin_password=ADMIN_PASSWORD,
        run_worker=False,
        forwarded_allow_ips="127.0.0.1",
    )
    listener = _listener()
    port = int(listener.getsockname()[1])
    options = {k: v for k, v in uvicorn_options(settings).items() if k != "log_config"}
    server = uvicorn.Server(uvicorn.Config(create_app(settings), **options))
    # the first request waits in the socket's backlog until start-up is done
    task = asyncio.create_task(server.serve(sockets=[listener]))
    try:
        async with client(f"http://127.0.0.1:{port}") as c:
            for _ in range(6):
                r = await c.post(
                    "/api/auth/token",
                    data={"username": "admin", "password": "wrong-wrong-wrong"},
                    headers={"X-Forwarded-For": "6.6.6.6"},
                )
            assert r.status_code == 429  # 6.6.6.6 is delayed…
            ok = await c.post(
                "/api/auth/token",
                data={"username": "admin", "password": ADMIN_PASSWORD},
                headers={"X-Forwarded-For": "7.7.7.7"},
            )
            assert ok.status_code == 200  # …the client behind the proxy at 7.7.7.7 is not
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, 20)
        listener.close()
