"""Outgoing webhooks: notices POSTed to ``ERRAND_WEBHOOK_URL``, signed as the Standard
Webhooks specification describes, from a durable outbox, retried with backoff.

Signing (https://www.standardwebhooks.com/): the secret is ``whsec_`` + base64 of the
key; the signed content is ``{webhook-id}.{webhook-timestamp}.{body}``; the signature is
``v1,`` + base64 of its HMAC-SHA256.  ``webhook-id`` is ``evt_`` + the delivery event's id,
the same on every retry, so a receiver can drop repeats.

The sender is its own task in the API process: the robot never waits for it.  A notice
is written to the outbox by the live feed (once, whichever process saw it first); the
sender takes due rows, POSTs each with a short timeout and records the outcome: 2xx is
delivered; anything else is tried again after ``BASE_DELAY_S · 2^(attempts-1)`` (at most
``MAX_DELAY_S``), and given up after ``MAX_ATTEMPTS``.  The URL and the secret are never
logged.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import hashlib
import hmac
import json
import logging
from collections.abc import Callable
from datetime import timedelta

import httpx

from app.core.clock import Clock
from app.core.security import webhook_key
from app.db.outbox import OutboxItem, SqlWebhookOutbox
from app.scheduler.notices import Notice

log = logging.getLogger("errand.webhooks")

BASE_DELAY_S = 5.0
MAX_DELAY_S = 3600.0
MAX_ATTEMPTS = 12
TIMEOUT_S = 5.0
LEASE = timedelta(seconds=60)
"""How long a taken row is not due again (longer than one attempt can take)."""


def sign(secret: str, msg_id: str, timestamp: int, body: bytes) -> str:
    """The ``webhook-signature`` header value: ``v1,<base64 HMAC-SHA256>``."""
    content = f"{msg_id}.{timestamp}.".encode() + body
    digest = hmac.new(webhook_key(secret), content, hashlib.sha256).digest()
    return "v1," + base64.b64encode(digest).decode()


def retry_delay(attempts: int) -> float | None:
    """Seconds before the next try after ``attempts`` failed ones; None: give up."""
    if attempts >= MAX_ATTEMPTS:
        return None
    return float(min(BASE_DELAY_S * 2.0 ** (attempts - 1), MAX_DELAY_S))


class WebhookSender:
    """Sends the outbox's due notices to one URL (see the module docstring)."""

    def __init__(
        self,
        outbox: SqlWebhookOutbox,
        url: str,
        secret: str,
        clock: Clock,
        *,
        poll_s: float = 1.0,
        client: Callable[[], httpx.AsyncClient] | None = None,
    ) -> None:
        webhook_key(secret)  # refuse a bad secret at once
        self._outbox = outbox
        self._url = url
        self._secret = secret
        self._clock = clock
        self._poll_s = poll_s
        self._client = client or (lambda: httpx.AsyncClient(timeout=TIMEOUT_S))
        self._wake = asyncio.Event()

    async def enqueue(self, notice: Notice) -> None:
        """Put a notice in the outbox (the live feed calls this) and send soon."""
        await self._outbox.add(
            notice.event_id, notice.kind.value, notice.to_json(), self._clock.now()
        )
        self._wake.set()

    async def run(self, stop: asyncio.Event) -> None:
        """Send due notices until ``stop``; a failing round is retried at the next."""
        async with self._client() as client:
            while not stop.is_set():
                try:
                    await self.send_due(client)
                except Exception as exc:  # the database may be briefly away
                    log.warning("webhooks: %s", type(exc).__name__)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._wake.wait(), timeout=self._poll_s)
                self._wake.clear()

    async def send_due(self, client: httpx.AsyncClient) -> int:
        """One round: send every due notice; returns how many were delivered."""
        delivered = 0
        for item in await self._outbox.take_due(self._clock.now(), LEASE):
            delivered += await self._send(client, item)
        return delivered

    async def _send(self, client: httpx.AsyncClient, item: OutboxItem) -> bool:
        body = json.dumps(
            {
                "type": f"delivery.{item.kind}",
                "timestamp": item.created_at.isoformat(),
                "data": item.payload,
            },
            separators=(",", ":"),
        ).encode()
        msg_id = f"evt_{item.event_id}"
        timestamp = int(self._clock.now().timestamp())
        headers = {
            "content-type": "application/json",
            "webhook-id": msg_id,
            "webhook-timestamp": str(timestamp),
            "webhook-signature": sign(self._secret, msg_id, timestamp, body),
        }
        try:
            answer = await client.post(self._url, content=body, headers=headers)
            error = None if 200 <= answer.status_code < 300 else f"HTTP {answer.status_code}"
        except httpx.HTTPError as exc:
            error = type(exc).__name__  # never the URL: it may carry credentials
        now = self._clock.now()
        if error is None:
            await self._outbox.delivered(item, now)
            return True
        delay = retry_delay(item.attempts + 1)
        retry_at = None if delay is None else now + timedelta(seconds=delay)
        await self._outbox.failed(item, error, retry_at)
        if retry_at is None:
            log.warning(
                "webhook %s given up after %d attempts: %s", msg_id, item.attempts + 1, error
            )
        return False


__all__ = ["WebhookSender", "retry_delay", "sign"]
