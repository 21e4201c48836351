"""The dashboard: static files from ``web/`` at ``/`` (after every API route)."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles


def find_web_dir() -> Path:
    # From a checkout the folder sits beside app/; an installed copy runs from the project.
    beside = Path(__file__).resolve().parents[3] / "web"
    return beside if beside.is_dir() else Path.cwd() / "web"


def mount_dashboard(app: FastAPI, web_dir: Path | None = None) -> None:
    """Serve ``web/index.html`` at ``/`` and its assets beside it."""
    directory = web_dir or find_web_dir()
    if directory.is_dir():
        app.mount("/", StaticFiles(directory=directory, html=True), name="dashboard")
