"""Refuse oversized and over-nested request bodies before anything parses them.

A body over :data:`MAX_BODY_BYTES` gets 413 however it is sent: a declared
``Content-Length`` over the limit is refused at once, and a body without one (chunked)
is read up to the limit and refused as soon as it passes it.  The body is read here in
full (at most 64 KiB) and handed on as one message, so no parser downstream ever sees
more than the limit, and a refusal can never be turned into a parser's 400.

A JSON body nested deeper than :data:`MAX_JSON_DEPTH` gets 422 before it is parsed:
Python's JSON parser recurses, and a 64 KiB body of ``[`` would otherwise end in a
``RecursionError`` (a 500).  No request body of this API needs more than a few levels.
"""

from __future__ import annotations

import json
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

MAX_BODY_BYTES = 64 * 1024
MAX_JSON_DEPTH = 32


def json_depth(body: bytes) -> int:
    """The deepest nesting of objects and arrays in a JSON text (strings skipped).

    A plain scan, so it works on any bytes, valid JSON or not.
    """
    depth = deepest = 0
    in_string = escaped = False
    for byte in body:
        if in_string:
            if escaped:
                escaped = False
            elif byte == 0x5C:  # backslash
                escaped = True
            elif byte == 0x22:  # quote
                in_string = False
        elif byte == 0x22:
            in_string = True
        elif byte in (0x5B, 0x7B):  # [ {
            depth += 1
            deepest = max(deepest, depth)
        elif byte in (0x5D, 0x7D):  # ] }
            depth -= 1
    return deepest


def _answer(status: int, loc: list[str], msg: str, type_: str) -> tuple[int, bytes]:
    body: dict[str, Any] = {"detail": [{"loc": loc, "msg": msg, "type": type_}]}
    return status, json.dumps(body).encode()


class BodySizeLimit:
    """ASGI middleware: 413 for a body over ``limit`` bytes, 422 for JSON nested too deep."""

    def __init__(self, app: ASGIApp, limit: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        too_large = _answer(
            413, ["body"], f"request body larger than {self.limit} bytes", "too_large"
        )
        if declared is not None and (not declared.isdigit() or int(declared) > self.limit):
            await self._refuse(send, *too_large)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await self._refuse(send, *too_large)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        content_type = headers.get(b"content-type", b"").lower()
        # FastAPI parses a body without a content type as JSON too
        if (not content_type or b"json" in content_type) and json_depth(body) > MAX_JSON_DEPTH:
            await self._refuse(
                send,
                *_answer(
                    422,
                    ["body"],
                    f"JSON nested deeper than {MAX_JSON_DEPTH} levels",
                    "too_deep",
                ),
            )
            return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()  # after the body: disconnects, for streaming answers

        await self.app(scope, replay, send)

    @staticmethod
    async def _refuse(send: Send, status: int, payload: bytes) -> None:
        await send(
            {
                "type": "http.response.start",
                "status": status,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"content-length", str(len(payload)).encode()),
                    (b"connection", b"close"),
                ],
            }
        )
        await send({"type": "http.response.body", "body": payload})
