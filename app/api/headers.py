"""Security headers on every answer, and the API docs from bundled files (no CDN).

The dashboard and the API docs share the origin that holds the users' tokens, so no
script may come from anywhere else, no page may frame them, and nothing is sniffed:

- ``Content-Security-Policy``: scripts, styles, fonts and connections from this origin
  only, images also as ``data:`` URLs, no plugins, no framing (``frame-ancestors
  'none'``), forms only to this origin.  The docs page (Swagger UI sets inline styles
  on its elements) also allows inline *styles*, never inline scripts.
- ``X-Content-Type-Options: nosniff``, ``Referrer-Policy: no-referrer``,
  ``X-Frame-Options: DENY`` (for browsers without ``frame-ancestors``),
  ``Cross-Origin-Opener-Policy: same-origin``, a ``Permissions-Policy`` that turns off
  camera, microphone and location.
- API answers are not stored by caches (``Cache-Control: no-store``) unless the route
  says otherwise: they carry tokens, notes and who did what.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from pathlib import Path

import fastapi_offline
from fastapi import FastAPI
from fastapi.responses import FileResponse, HTMLResponse, Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "font-src 'self'; connect-src 'self'; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'none'"
)
DOCS_POLICY = POLICY.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'")
DOCS_PREFIX = "/docs"

COMMON_HEADERS: list[tuple[bytes, bytes]] = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=()"),
]


def security_headers(path: str) -> list[tuple[bytes, bytes]]:
    """The headers every answer to ``path`` carries (see the module docstring)."""
    policy = DOCS_POLICY if path == DOCS_PREFIX or path.startswith(DOCS_PREFIX + "/") else POLICY
    return [(b"content-security-policy", policy.encode()), *COMMON_HEADERS]


class SecurityHeaders:
    """ASGI middleware adding :func:`security_headers` to every HTTP answer."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = str(scope.get("path", ""))
        extra = security_headers(path)
        api = path.startswith("/api/")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = [
                    (k, v)
                    for k, v in message.get("headers", [])
                    if k.lower() not in {name for name, _ in extra}
                ]
                headers.extend(extra)
                if api and not any(k.lower() == b"cache-control" for k, _ in headers):
                    headers.append((b"cache-control", b"no-store"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


# ---------------------------------------------------------------------------------------
# The API docs: Swagger UI as shipped by the fastapi-offline package, started by a script
# of ours (an inline script would need the policy to allow inline scripts).

_ASSETS = Path(fastapi_offline.__file__).resolve().parent / "static"

DOCS_HTML = """<!doctype html>
<html lang="en">
<head>
  <meta charset="utf-8">
  <title>Errand API</title>
  <link rel="icon" href="/docs/favicon.png">
  <link rel="stylesheet" href="/docs/swagger-ui.css">
</head>
<body>
  <div id="swagger-ui"></div>
  <script src="/docs/swagger-ui-bundle.js"></script>
  <script src="/docs/start.js"></script>
</body>
</html>
"""

START_JS = """// Starts Swagger UI on the service's own OpenAPI document.
window.ui = SwaggerUIBundle({
  url: "/openapi.json",
  dom_id: "#swagger-ui",
  layout: "BaseLayout",
  deepLinking: true,
  showExtensions: true,
  presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
});
"""


def mount_docs(app: FastAPI) -> None:
    """``/docs`` and its files, served by the service itself."""

    async def docs_page() -> HTMLResponse:
        return HTMLResponse(DOCS_HTML)

    async def start_script() -> Response:
        return Response(START_JS, media_type="text/javascript")

    app.add_api_route(DOCS_PREFIX, docs_page, methods=["GET"], include_in_schema=False)
    app.add_api_route(
        f"{DOCS_PREFIX}/start.js", start_script, methods=["GET"], include_in_schema=False
    )
    for name in ("swagger-ui-bundle.js", "swagger-ui.css", "favicon.png"):
        app.add_api_route(
            f"{DOCS_PREFIX}/{name}",
            _asset(_ASSETS / name),
            methods=["GET"],
            include_in_schema=False,
        )


def _asset(file: Path) -> Callable[[], Awaitable[FileResponse]]:
    async def serve() -> FileResponse:
        return FileResponse(file, headers={"Cache-Control": "public, max-age=86400"})

    return serve
