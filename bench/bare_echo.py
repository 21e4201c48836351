"""The baseline for bench/api_load.py: a bare FastAPI app that answers without work.

``POST /echo`` returns the JSON it got (201, like a submission); ``PUT /queue`` stores a
JSON document that ``GET /queue`` then returns as it is.  Run: ``bare_echo.py PORT``.
"""

from __future__ import annotations

import sys
from typing import Any

import uvicorn
from fastapi import FastAPI, Request, Response

app = FastAPI()
_queue: dict[str, bytes] = {"body": b'{"data": [], "count": 0}'}


@app.get("/healthz")
async def healthz() -> dict[str, str]:
    return {"status": "ok"}


@app.post("/echo", status_code=201)
async def echo(body: dict[str, Any]) -> dict[str, Any]:
    return body


@app.put("/queue", status_code=204)
async def put_queue(request: Request) -> Response:
    _queue["body"] = await request.body()
    return Response(status_code=204)


@app.get("/queue")
async def get_queue() -> Response:
    return Response(_queue["body"], media_type="application/json")


if __name__ == "__main__":
    uvicorn.run(app, host="127.0.0.1", port=int(sys.argv[1]), log_level="warning")
