"""``GET /metrics``: Prometheus' text format, for loopback clients or with a token.

Open to clients on the loopback interface (a Prometheus on the same machine, or behind
the same proxy that forwards only the addresses it should); from anywhere else only
with ``Authorization: Bearer $ERRAND_METRICS_TOKEN``.  Also the middleware that times
every HTTP request by its route template.
"""

from __future__ import annotations

import hmac
import ipaddress
import time
from typing import Annotated

from fastapi import APIRouter, Header, Request, Response, status
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.deps import ContainerDep
from app.api.errors import problem
from app.db.figures import delivery_counts
from app.metrics import CONTENT_TYPE, Metrics

router = APIRouter(tags=["metrics"])

# Streams last as long as a page is open: their duration is not a latency.
UNTIMED = frozenset({"/api/events"})


def _loopback(request: Request) -> bool:
    host = request.client.host if request.client is not None else ""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@router.get(
    "/metrics",
    response_class=Response,
    responses={
        200: {"content": {CONTENT_TYPE: {}}, "description": "the metrics"},
        403: {"description": "not from loopback and no (or a wrong) ERRAND_METRICS_TOKEN"},
    },
)
async def metrics(
    request: Request,
    container: ContainerDep,
    authorization: Annotated[str | None, Header()] = None,
) -> Response:
    """Deliveries by final state, on-time ratio, queue depth, planner decision time,
    HTTP latency by route, robot state and the simulator's real-time factor."""
    token = container.settings.metrics_token
    given = (authorization or "").removeprefix("Bearer ").strip()
    allowed = _loopback(request) or (
        token is not None
        and bool(given)
        and hmac.compare_digest(given.encode(), token.get_secret_value().encode())
    )
    if not allowed:
        raise problem(
            status.HTTP_403_FORBIDDEN,
            "metrics are served to loopback clients, or with the bearer ERRAND_METRICS_TOKEN",
            type_="forbidden",
        )
    by_status, delivered, on_time = await delivery_counts(container.db)
    container.metrics.set_queue_figures(by_status, delivered, on_time)
    return Response(container.metrics.render(), media_type=CONTENT_TYPE)


class RequestTimer:
    """ASGI middleware: each HTTP request's time to its last byte, by route template
    (``unmatched`` for paths no route has, so the label set stays small)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        answered = 500

        async def sending(message: Message) -> None:
            nonlocal answered
            if message["type"] == "http.response.start":
                answered = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, sending)
        finally:
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            app = scope.get("app")
            container = getattr(getattr(app, "state", None), "container", None)
            found: Metrics | None = getattr(container, "metrics", None)
            if found is not None and route not in UNTIMED:
                found.observe_request(
                    route, scope.get("method", "GET"), answered, time.perf_counter() - started
                )
