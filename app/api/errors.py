"""Errors as the API answers them.

Every 4xx body has FastAPI's validation shape, ``{"detail": [{"loc", "msg", "type"}]}``,
so a client reads the field (``loc``) and the reason (``msg``) the same way whether the
request was malformed or refused by a domain rule.  Nothing is ever a 500 for bad input.
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from app.scheduler.errors import (
    DomainError,
    InvalidTransition,
    NotFound,
    PermissionDenied,
    QueueFull,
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
        429: "too many attempts; retry after the number of seconds in Retry-After",
        503: "the queue is full; try again later",
    }
    return {code: {"model": ErrorPublic, "description": descriptions[code]} for code in codes}


def _allowed_methods(request: Request) -> list[str]:
    methods: set[str] = set()
    for route in request.app.router.routes:
        match, _ = route.matches(request.scope)
        if match is not Match.NONE:
            methods |= set(getattr(route, "methods", None) or ())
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
