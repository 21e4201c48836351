"""The dashboard: the files of ``web/``, one GET route each, after every API route.

One route per file rather than a mount or a catch-all at ``/``: those would claim paths
under ``/api`` too, so a wrong method there would get the file server's 405 or 404
instead of the API's own answer.  The files are listed when the app is built.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse


def find_web_dir() -> Path:
    # From a checkout the folder sits beside app/; an installed copy runs from the project.
    beside = Path(__file__).resolve().parents[3] / "web"
    return beside if beside.is_dir() else Path.cwd() / "web"


def _serve(app: FastAPI, url: str, file: Path) -> None:
    async def serve_file() -> FileResponse:
        return FileResponse(file, headers={"Cache-Control": "no-cache"})

    app.add_api_route(url, serve_file, methods=["GET"], include_in_schema=False)


def mount_dashboard(app: FastAPI, web_dir: Path | None = None) -> None:
    """Serve ``web/index.html`` at ``/`` and every other file of ``web/`` at its path."""
    root = (web_dir or find_web_dir()).resolve()
    if not root.is_dir():
        return
    for file in sorted(p for p in root.rglob("*") if p.is_file()):
        relative = file.relative_to(root).as_posix()
        if relative.startswith(".") or relative.startswith("api/"):
            continue
        _serve(app, f"/{relative}", file)
        if file.name == "index.html":
            folder = relative[: -len("index.html")]
            _serve(app, f"/{folder}", file)
