"""Webhooks: signed as Standard Webhooks says, sent from the outbox, retried, and never in
the robot's way."""

from __future__ import annotations

import asyncio
import base64
import contextlib
import hashlib
import hmac
import json
import socket
from collections.abc import AsyncIterator
from datetime import UTC, datetime, timedelta
from typing import Any

import httpx
import pytest
import uvicorn

from app.accounts.service import AccountService
from app.core.clock import ManualClock
from app.core.roles import Role
from app.db.engine import Database
from app.db.outbox import SqlWebhookOutbox
from app.db.queue_repository import SqlQueueStore
from app.db.robot_repository import SqlRobotStore
from app.robot import load_world
from app.robot.worker import RobotWorker, WorkerConfig
from app.scheduler.model import Actor, DeliveryStatus
from app.scheduler.notices import Notice, NoticeKind
from app.scheduler.service import QueueService
from app.webhooks import WebhookSender, sign

SQLITE = pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
SECRET = "whsec_" + base64.b64encode(b"errand-test-key-0123456789abcdef").decode()
T0 = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
WORLD = load_world()


def verify(secret: str, headers: httpx.Headers | dict[str, str], body: bytes) -> bool:
    """The receiver's side, written from the specification (not from the sender's code)."""
    key = base64.b64decode(secret.removeprefix("whsec_"))
    signed = f"{headers['webhook-id']}.{headers['webhook-timestamp']}.".encode() + body
    expected = base64.b64encode(hmac.new(key, signed, hashlib.sha256).digest()).decode()
    offered = [
        s.split(",", 1)[1] for s in headers["webhook-signature"].split() if s.startswith("v1,")
    ]
    return any(hmac.compare_digest(expected, o) for o in offered)


def test_the_signature_is_the_specifications() -> None:
    # the example of the Standard Webhooks specification
    secret = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"
    body = b'{"test": 2432232314}'
    signature = sign(secret, "msg_p5jXN8AQM9LWM0D4loKWxJek", 1614265330, body)
    assert signature == "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE="


def notice(event_id: int, kind: NoticeKind = NoticeKind.DELIVERED) -> Notice:
    return Notice(kind, 7, 1, T0, f"#7 {kind.value}", event_id, {"lateness_s": -60.0})


class Receiver:
    """An HTTP receiver on 127.0.0.1 that answers ``status`` and keeps what it got."""

    def __init__(self) -> None:
        self.status = 204
        self.got: list[tuple[dict[str, str], bytes]] = []

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            return
        body = b""
        while True:
            message = await receive()
            body += message.get("body", b"")
            if not message.get("more_body"):
                break
        headers = {k.decode(): v.decode() for k, v in scope["headers"]}
        self.got.append((headers, body))
        await send({"type": "http.response.start", "status": self.status, "headers": []})
        await send({"type": "http.response.body", "body": b""})


@pytest.fixture
async def receiver() -> AsyncIterator[tuple[Receiver, str]]:
    app = Receiver()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning"))
    task = asyncio.create_task(server.serve())
    for _ in range(200):  # bounded: 10 s
        if server.started:
            break
        await asyncio.sleep(0.05)
    assert server.started
    port = server.servers[0].sockets[0].getsockname()[1]
    try:
        yield app, f"http://127.0.0.1:{port}/hooks"
    finally:
        server.should_exit = True
        await asyncio.wait_for(task, timeout=10)


@SQLITE
async def test_a_receiver_gets_a_signed_notice_once_and_a_refusal_is_retried_later(
    db: Database, receiver: tuple[Receiver, str]
) -> None:
    app, url = receiver
    clock = ManualClock(T0)
    outbox = SqlWebhookOutbox(db)
    sender = WebhookSender(outbox, url, SECRET, clock)
    await sender.enqueue(notice(41))
    await sender.enqueue(notice(41))  # the same event seen by a second process: one row
    async with httpx.AsyncClient(timeout=5) as client:
        assert await sender.send_due(client) == 1
        assert await sender.send_due(client) == 0  # delivered: never again
        ((headers, body),) = app.got
        assert verify(SECRET, headers, body)
        assert not verify(SECRET, {**headers, "webhook-id": "evt_42"}, body)
        assert headers["webhook-id"] == "evt_41"
        payload = json.loads(body)
        assert payload["type"] == "delivery.delivered"
        assert payload["data"]["delivery_id"] == 7 and payload["data"]["type"] == "delivered"

        app.status = 503
        await sender.enqueue(notice(43, NoticeKind.FAILED))
        assert await sender.send_due(client) == 0
        rows = {
            item.event_id: (item, nxt, done, err) for item, nxt, done, err in await outbox.items()
        }
        item, nxt, done, err = rows[43]
        assert (item.attempts, done, err) == (1, None, "HTTP 503")
        assert nxt == T0 + timedelta(seconds=5)  # the first back-off
        clock.advance(4)
        assert await sender.send_due(client) == 0 and len(app.got) == 2  # not due yet
        clock.advance(1)
        app.status = 200
        assert await sender.send_due(client) == 1 and len(app.got) == 3
        assert all(verify(SECRET, h, b) for h, b in app.got)
        assert rows[41][2] is not None  # the first was marked delivered


class Recording(httpx.AsyncHTTPTransport):
    """A transport that notes the robot's step when each request starts and when it ends."""

    def __init__(self, worker: list[RobotWorker]) -> None:
        super().__init__()
        self.worker = worker
        self.started: list[int] = []
        self.ended: list[int] = []

    def _step(self) -> int:
        sim = self.worker[0].sim if self.worker else None
        return sim.step_count if sim is not None else 0

    async def handle_async_request(self, request: httpx.Request) -> httpx.Response:
        self.started.append(self._step())
        try:
            return await super().handle_async_request(request)
        finally:
            self.ended.append(self._step())


async def run_deliver(
    db: Database, name: str, *, sender_url: str | None
) -> tuple[int, Recording | None, int]:
    """room4 → room1 at speed 0, with a sender to ``sender_url`` running beside it.
    Returns the delivery's steps, the sender's transport and how many of its requests
    had ended when the delivery was done."""
    clock = ManualClock(T0)
    queue = QueueService(SqlQueueStore(db), clock, rooms=WORLD.rooms)
    user = await AccountService(db, clock).create_user(name, f"{name}-pass-phrase-7", Role.MEMBER)
    actor = Actor(user.id, user.role)
    worker = RobotWorker(
        WORLD,
        queue,
        SqlRobotStore(db),
        clock,
        config=WorkerConfig(doors_poll_s=None, robot_id=f"r-{name}"),
        speed=0.0,
        advance_time=clock.advance,
    )
    stop = asyncio.Event()
    transport = None
    sending = None
    if sender_url is not None:
        transport = Recording([worker])
        recorder = transport
        sender = WebhookSender(
            SqlWebhookOutbox(db),
            sender_url,
            SECRET,
            clock,
            poll_s=0.05,
            # far longer than the delivery takes: the POST is in flight all along
            client=lambda: httpx.AsyncClient(transport=recorder, timeout=60.0),
        )
        for event_id in range(1000, 1003):
            await sender.enqueue(notice(event_id))
        sending = asyncio.create_task(sender.run(stop))
        for _ in range(2000):  # bounded: until the first POST is on its way
            if transport.started:
                break
            await asyncio.sleep(0.005)
        assert transport.started, "the sender never tried"
    view = await queue.submit(
        actor, from_room="room4", to_room="room1", deadline=T0 + timedelta(hours=1)
    )
    running = asyncio.create_task(worker.run(stop))
    try:
        for _ in range(50_000):  # bounded: the worker runs in between
            if (await queue.get(actor, view.id)).status.is_terminal:
                break
            await asyncio.sleep(0.002)
        ended = len(transport.ended) if transport is not None else 0
    finally:
        stop.set()
        await asyncio.wait_for(running, timeout=30)
        if sending is not None:
            sending.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sending
    done = await queue.get(actor, view.id)
    assert done.status is DeliveryStatus.DONE
    return worker.stats.tasks[view.id].steps, transport, ended


@SQLITE
async def test_a_receiver_that_never_answers_does_not_slow_the_robot(db: Database) -> None:
    baseline, _, _ = await run_deliver(db, "una", sender_url=None)
    # a listening socket that never answers: the POST waits (its timeout is a minute)
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(16)
        url = f"http://127.0.0.1:{silent.getsockname()[1]}/hooks"
        steps, transport, ended = await run_deliver(db, "vic", sender_url=url)
    assert transport is not None
    assert steps == baseline  # the same delivery, step for step
    assert transport.started[0] == 0 and ended == 0  # POSTed before the robot's first step,
    # and still unanswered when the delivery was done
    assert steps > 300
