"""``GET /api/events``: the live feed as Server-Sent Events; ``POST /api/events/ticket``.

Event types: ``queue`` (a delivery changed; ``id`` is the event's id, so a client that
reconnects with ``Last-Event-ID`` is sent what it missed), ``robot`` (telemetry, at most
10 a second), ``world`` (doors, speed) and ``notice`` (for the signed-in user only).

Signing in to the feed: with ``Authorization: Bearer …`` (any HTTP client), or, since
browsers' EventSource cannot send headers, with ``?ticket=`` from
``POST /api/events/ticket``: a ticket works once, within 30 s.  A bearer token is never
taken from the URL.  The stream ends when its token is signed out, expires or its user
is deactivated (checked every :data:`RECHECK_S` seconds, and at once after a sign-out
in this process), and a user holds at most ``ERRAND_MAX_STREAMS_PER_USER`` streams open
in one process.
"""

from __future__ import annotations

import asyncio
import json
import logging
import re
from collections.abc import AsyncIterator, Callable
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Request, status
from pydantic import BaseModel
from sse_starlette import EventSourceResponse, ServerSentEvent
from starlette.types import Receive, Scope, Send

from app.accounts.service import User
from app.api.deps import ContainerDep, CurrentUser, TokenDep
from app.api.errors import problem, responses
from app.core.security import token_digest
from app.events import QUEUE, LiveEvent, queue_event

router = APIRouter(prefix="/api", tags=["events"])
log = logging.getLogger("errand.api")

REPLAY_LIMIT = 1000
KEEPALIVE_S = 15.0
RECHECK_S = 1.0
"""How often an open stream asks whether its token still lives (seconds)."""
MAX_EVENT_ID = 2**53
_EVENT_ID = re.compile(r"^[0-9]{1,16}$")


class TicketPublic(BaseModel):
    """A single-use ticket for ``GET /api/events?ticket=…`` (valid for 30 s)."""

    ticket: str
    expires_at: datetime


@router.post("/events/ticket", response_model=TicketPublic, responses=responses(401, 413))
async def events_ticket(user: CurrentUser, container: ContainerDep, token: TokenDep) -> Any:
    """A ticket that opens the live feed once, as the signed-in user's token.

    For browsers, whose EventSource cannot send an ``Authorization`` header: the ticket
    goes in the URL instead of the token, and is worthless once used or 30 s old.
    """
    assert token is not None  # CurrentUser guarantees a live token
    issued = await container.accounts.issue_ticket(token)
    return TicketPublic(ticket=issued.token, expires_at=issued.expires_at)


def _sse(event: LiveEvent) -> ServerSentEvent:
    return ServerSentEvent(
        data=json.dumps(event.data, separators=(",", ":")),
        event=event.kind,
        id=str(event.id) if event.id is not None else None,
    )


def _unauthorised() -> Exception:
    exc = problem(
        status.HTTP_401_UNAUTHORIZED,
        "not signed in: send Authorization: Bearer, or a ticket from POST /api/events/ticket "
        "(used, expired and revoked ones do not work)",
        loc=("query", "ticket"),
        type_="unauthorized",
    )
    exc.headers = {"WWW-Authenticate": "Bearer"}
    return exc


class CountedStream(EventSourceResponse):
    """An event stream that gives back its place in the per-user count when it ends,
    whether it ran, failed or never started."""

    def __init__(self, content: Any, release: Callable[[], None], **kwargs: Any) -> None:
        super().__init__(content, **kwargs)
        self._release = release

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            self._release()


@router.get(
    "/events",
    response_class=EventSourceResponse,
    responses={
        200: {"content": {"text/event-stream": {}}, "description": "the live feed"},
        **responses(401, 422, 429),
    },
)
async def events(
    request: Request,
    container: ContainerDep,
    authorization: Annotated[str | None, Header()] = None,
    ticket: Annotated[
        str | None,
        Query(max_length=128, description="from POST /api/events/ticket; works once"),
    ] = None,
    last_event_id: Annotated[
        str | None,
        Header(alias="Last-Event-ID", description="replay queue events after this id"),
    ] = None,
    after: Annotated[
        int | None, Query(ge=0, le=MAX_EVENT_ID, description="replay queue events after this id")
    ] = None,
) -> EventSourceResponse:
    """Subscribe to queue, robot, world and notice events."""
    since = after
    if last_event_id is not None:
        if not _EVENT_ID.fullmatch(last_event_id) or int(last_event_id) > MAX_EVENT_ID:
            raise problem(
                422,
                f"must be an event id: a whole number from 0 to {MAX_EVENT_ID}",
                loc=("header", "Last-Event-ID"),
                type_="value_error",
            )
        since = int(last_event_id)
    digest: str | None = None
    if authorization and authorization.lower().startswith("bearer "):
        digest = token_digest(authorization[7:].strip())
    elif ticket:
        digest = await container.accounts.redeem_ticket(ticket)
    found = await container.accounts.resolve_digest(digest) if digest else None
    if digest is None or found is None:
        raise _unauthorised()
    user: User = found
    token: str = digest

    cap = container.settings.max_streams_per_user
    if container.streams.get(user.id, 0) >= cap:
        exc = problem(
            status.HTTP_429_TOO_MANY_REQUESTS,
            f"at most {cap} live feeds per user at once; close one (another tab?) first",
            loc=("query", "ticket"),
            type_="too_many_streams",
        )
        exc.headers = {"Retry-After": "5"}
        raise exc
    container.streams[user.id] = container.streams.get(user.id, 0) + 1
    released = False

    def release() -> None:
        nonlocal released
        if not released:
            released = True
            left = container.streams.get(user.id, 1) - 1
            if left > 0:
                container.streams[user.id] = left
            else:
                container.streams.pop(user.id, None)

    async def still_signed_in() -> bool:
        return await container.accounts.resolve_digest(token) is not None

    async def stream() -> AsyncIterator[ServerSentEvent]:
        def accepts(event: LiveEvent) -> bool:
            return event.for_user(user.id, user.is_operator)

        try:
            async with container.hub.subscribe(accepts) as subscription:
                replayed = 0
                if since is not None:
                    for record in await container.queue.events_since(since, limit=REPLAY_LIMIT):
                        replayed = max(replayed, record.id)
                        yield _sse(queue_event(record))
                for robot in list(container.hub.last_robot.values()):
                    yield _sse(LiveEvent("robot", robot))
                loop = asyncio.get_running_loop()
                quiet_since = loop.time()
                while True:
                    try:
                        event = await asyncio.wait_for(subscription.queue.get(), RECHECK_S)
                    except TimeoutError:
                        event = None
                    if not await still_signed_in():
                        return  # signed out, expired or deactivated: the feed ends
                    if event is None:
                        if loop.time() - quiet_since >= KEEPALIVE_S:
                            quiet_since = loop.time()
                            if await request.is_disconnected():
                                return
                            yield ServerSentEvent(comment="keep-alive")
                        continue
                    quiet_since = loop.time()
                    if event.kind == QUEUE and event.id is not None and event.id <= replayed:
                        continue  # already sent in the replay
                    yield _sse(event)
        except Exception as exc:  # one line, not a traceback per stream
            log.warning("live feed of user %s ended: %s: %s", user.id, type(exc).__name__, exc)
        finally:
            release()

    return CountedStream(stream(), release, ping=None, status_code=status.HTTP_200_OK)
