"""``GET /api/events``: the live feed as Server-Sent Events.

Event types: ``queue`` (a delivery changed; ``id`` is the event's id, so a client that
reconnects with ``Last-Event-ID`` is sent what it missed), ``robot`` (telemetry, at most
10 a second), ``world`` (doors, speed) and ``notice`` (for the signed-in user only).
Browsers' EventSource cannot send headers, so the token may also come as
``?access_token=``.
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, status
from sse_starlette import EventSourceResponse, ServerSentEvent

from app.api.deps import ContainerDep, get_current_user
from app.api.errors import responses
from app.events import QUEUE, LiveEvent, queue_event

router = APIRouter(prefix="/api", tags=["events"])

REPLAY_LIMIT = 1000
KEEPALIVE_S = 15.0


def _sse(event: LiveEvent) -> ServerSentEvent:
    return ServerSentEvent(
        data=json.dumps(event.data, separators=(",", ":")),
        event=event.kind,
        id=str(event.id) if event.id is not None else None,
    )


@router.get(
    "/events",
    response_class=EventSourceResponse,
    responses={
        200: {"content": {"text/event-stream": {}}, "description": "the live feed"},
        **responses(401, 422),
    },
)
async def events(
    request: Request,
    container: ContainerDep,
    authorization: Annotated[str | None, Header()] = None,
    access_token: Annotated[str | None, Query(max_length=128)] = None,
    last_event_id: Annotated[str | None, Header(alias="Last-Event-ID", max_length=20)] = None,
    after: Annotated[
        int | None, Query(ge=0, description="replay queue events after this id")
    ] = None,
) -> EventSourceResponse:
    """Subscribe to queue, robot, world and notice events."""
    token = access_token
    if authorization and authorization.lower().startswith("bearer "):
        token = authorization[7:]
    user = await get_current_user(container, token)
    since = after
    if last_event_id is not None and last_event_id.isdigit():
        since = int(last_event_id)

    async def stream() -> AsyncIterator[ServerSentEvent]:
        def accepts(event: LiveEvent) -> bool:
            return event.user_id is None or event.user_id == user.id

        async with container.hub.subscribe(accepts) as subscription:
            replayed = 0
            if since is not None:
                for record in await container.queue.events_since(since, limit=REPLAY_LIMIT):
                    replayed = max(replayed, record.id)
                    yield _sse(queue_event(record))
            for robot in list(container.hub.last_robot.values()):
                yield _sse(LiveEvent("robot", robot))
            while True:
                try:
                    event = await asyncio.wait_for(subscription.queue.get(), KEEPALIVE_S)
                except TimeoutError:
                    if await request.is_disconnected():
                        return
                    yield ServerSentEvent(comment="keep-alive")
                    continue
                if event.kind == QUEUE and event.id is not None and event.id <= replayed:
                    continue  # already sent in the replay
                yield _sse(event)

    return EventSourceResponse(stream(), ping=None, status_code=status.HTTP_200_OK)
