"""Errors as the API answers them.

Every 4xx body has FastAPI's validation shape, ``{"detail": [{"loc", "msg", "type"}]}``,
so a client reads the field (``loc``) and the reason (``msg``) the same way whether the
request was malformed or refused by a domain rule.  Nothing is ever a 500 for bad input.
"""

from __future__ import annotations

import logging
import re
import traceback
from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import BaseRoute

from app.api.headers import security_headers
from app.scheduler.errors import (
    DomainError,
    InvalidTransition,
    NotFound,
    PermissionDenied,
    QueueFull,
    QuotaExceeded,
    ReportMismatch,
    ValidationFailed,
)


class ErrorItem(BaseModel):
    """One problem: where (``loc``), why (``msg``), and a machine-readable ``type``."""

    loc: list[str | int]
    msg: str
    type: str


class ErrorPublic(BaseModel):
    """The body of every 4xx answer."""

    detail: list[ErrorItem]


log = logging.getLogger("errand.api")
_seen_failures: set[tuple[str, ...]] = set()


def problem(
    status_code: int, msg: str, *, loc: tuple[str | int, ...] = (), type_: str = "error"
) -> HTTPException:
    """An ``HTTPException`` whose body is an :class:`ErrorPublic`."""
    return HTTPException(
        status_code=status_code, detail=[{"loc": list(loc), "msg": msg, "type": type_}]
    )


def not_found(what: str = "delivery") -> HTTPException:
    return problem(status.HTTP_404_NOT_FOUND, f"{what} not found", type_="not_found")


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI declarations of the error answers a route can give."""
    descriptions = {
        400: "malformed request",
        401: "not signed in, or the token expired or was revoked",
        403: "signed in, but not allowed (operators only)",
        404: "no such resource (or not yours)",
        409: "the resource is in a state that does not allow this",
        413: "request body too large",
        422: "a field is invalid; `loc` names it and `msg` says why",
        429: "too many at once (sign-ins, open deliveries or live feeds); Retry-After says "
        "when to try again where waiting helps",
        503: "the queue is full or the database is unavailable; try again later",
    }
    return {code: {"model": ErrorPublic, "description": descriptions[code]} for code in codes}


AllowTable = list[tuple[re.Pattern[str], frozenset[str]]]


def allow_table(routes: Iterable[BaseRoute]) -> AllowTable:
    """Each route's path pattern and methods, for the ``Allow`` header of a 405.

    Built once the app's routes are all added, from the routes themselves (the routers'
    own lists: the app's list may hold wrappers that do not show their paths).
    """
    table: AllowTable = []
    for route in routes:
        pattern = getattr(route, "path_regex", None)
        methods = getattr(route, "methods", None)
        if isinstance(pattern, re.Pattern) and methods:
            table.append((pattern, frozenset(methods)))
    return table


def _allowed_methods(request: Request) -> list[str]:
    table: AllowTable = getattr(request.app.state, "allow_table", [])
    path = request.url.path
    methods: set[str] = set()
    for pattern, route_methods in table:
        if pattern.match(path):
            methods |= route_methods
    return sorted(methods)


def _normalise(detail: Any) -> list[dict[str, Any]]:
    if isinstance(detail, list):
        return detail
    return [{"loc": [], "msg": str(detail), "type": "error"}]


DOMAIN_STATUS: dict[type[DomainError], int] = {
    NotFound: status.HTTP_404_NOT_FOUND,
    ValidationFailed: status.HTTP_422_UNPROCESSABLE_CONTENT,
    InvalidTransition: status.HTTP_409_CONFLICT,
    ReportMismatch: status.HTTP_409_CONFLICT,
    PermissionDenied: status.HTTP_403_FORBIDDEN,
    QueueFull: status.HTTP_503_SERVICE_UNAVAILABLE,
    QuotaExceeded: status.HTTP_429_TOO_MANY_REQUESTS,
}


def domain_problem(exc: DomainError) -> HTTPException:
    """The HTTP answer to a domain error (``field`` becomes ``loc``)."""
    code = next(
        (c for cls, c in DOMAIN_STATUS.items() if isinstance(exc, cls)),
        status.HTTP_409_CONFLICT,
    )
    loc: tuple[str, ...] = ("body", *exc.field.split(".")) if exc.field else ()
    if isinstance(exc, NotFound):
        loc = ("path", "delivery_id")
    return problem(code, exc.message, loc=loc, type_=exc.code)


def install_error_handlers(app: FastAPI) -> None:
    """Make every error answer an :class:`ErrorPublic`."""

    @app.exception_handler(DomainError)
    async def _domain(request: Request, exc: DomainError) -> JSONResponse:
        answer = domain_problem(exc)
        return JSONResponse({"detail": answer.detail}, status_code=answer.status_code)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == status.HTTP_405_METHOD_NOT_ALLOWED:
            # Starlette names only the first route's methods; a path may have several.
            headers["Allow"] = ", ".join(_allowed_methods(request))
        return JSONResponse(
            {"detail": _normalise(exc.detail)}, status_code=exc.status_code, headers=headers
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        # A bug, not bad input.  One line per request; the traceback only the first time
        # this exception is raised at this place, so a repeated request cannot flood the log.
        where = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        key = (type(exc).__name__, *(f"{f.filename}:{f.lineno}" for f in where))
        first = key not in _seen_failures
        if first and len(_seen_failures) < 1000:
            _seen_failures.add(key)
        log.error(
            "%s %s failed: %s: %s",
            request.method,
            request.url.path,
            type(exc).__name__,
            str(exc)[:200],
            exc_info=exc if first else None,
        )
        headers = {k.decode(): v.decode() for k, v in security_headers(request.url.path)}
        return JSONResponse(
            {"detail": [{"loc": [], "msg": "internal error", "type": "internal"}]},
            status_code=status.HTTP_500_INTERNAL_SERVER_ERROR,
            headers=headers,
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        items = [
            {
                "loc": [p if isinstance(p, int | str) else str(p) for p in err.get("loc", ())],
                "msg": str(err.get("msg", "invalid")),
                "type": str(err.get("type", "value_error")),
            }
            for err in exc.errors()
        ]
        return JSONResponse({"detail": items}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)
