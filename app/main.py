"""The service: ``create_app(settings)`` is the FastAPI application of ``errand serve``.

Its lifespan builds the process through :mod:`app.bootstrap` (the services, and the
robot workers when ``run_worker`` is on), starts the live feed and the change listener,
and tears everything down again.
"""

from __future__ import annotations

import asyncio
import logging
import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI

from app import __version__, bootstrap
from app.api.errors import allow_table, install_error_handlers
from app.api.headers import SecurityHeaders, mount_docs
from app.api.limits import BodySizeLimit
from app.api.queue_cache import QueueCache
from app.api.routes import (
    auth,
    deliveries,
    events,
    health,
    metrics,
    queue,
    robots,
    stats,
    users,
    world,
)
from app.api.routes.web import mount_dashboard
from app.container import Container
from app.core.clock import Clock
from app.core.config import Settings
from app.db.feed import latest_event_id
from app.db.notify import listen

log = logging.getLogger("errand")


def create_app(settings: Settings | None = None, clock: Clock | None = None) -> FastAPI:
    """A ready-to-serve application; nothing connects until the lifespan starts."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        container = bootstrap.build(settings, clock=clock)
        app.state.container = container
        await _ensure_first_operator(container, settings)
        stop = asyncio.Event()
        await container.feed.start_at_latest(await latest_event_id(container.db))
        tasks: list[asyncio.Task[Any]] = [
            asyncio.create_task(container.feed.run(stop), name="queue-feed")
        ]
        tasks.append(
            asyncio.create_task(
                listen(settings.database_url, lambda _table: container.wake_workers(), stop),
                name="change-listener",
            )
        )
        if container.webhooks is not None:
            tasks.append(asyncio.create_task(container.webhooks.run(stop), name="webhooks"))
        observer = bootstrap.build_observer(container)
        if observer is not None:  # the robots live in a world process: show its robots
            tasks.append(asyncio.create_task(observer.run(stop), name="world-observer"))
        elif settings.run_worker:
            for worker in await bootstrap.build_workers(container):
                tasks.append(asyncio.create_task(worker.run(stop), name=f"robot-{worker.robot_id}"))
        try:
            yield
        finally:
            stop.set()
            # the worker saves its snapshot on the way out; give it a moment, then cancel
            _done, pending = await asyncio.wait(tasks, timeout=5)
            for task in pending:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            await container.close()

    app = FastAPI(
        title="Errand",
        version=__version__,
        summary="Office deliveries by a robot with a hybrid behaviour-network architecture",
        lifespan=lifespan,
        # the docs come from bundled files (app.api.headers), never from a CDN
        docs_url=None,
        redoc_url=None,
        swagger_ui_oauth2_redirect_url=None,
    )
    app.state.queue_cache = QueueCache()
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit)
    app.add_middleware(metrics.RequestTimer)
    app.add_middleware(SecurityHeaders)  # added last: outermost, so every answer has them
    routers = (
        health.router,
        auth.router,
        users.router,
        deliveries.router,
        queue.router,
        robots.router,
        world.router,
        events.router,
        metrics.router,
        stats.router,
    )
    for router in routers:
        app.include_router(router)
    mount_docs(app)
    mount_dashboard(app)
    app.state.allow_table = allow_table(
        [*(r for router in routers for r in router.routes), *app.router.routes]
    )
    return app


async def _ensure_first_operator(container: Container, settings: Settings) -> None:
    """Create the operator ``admin`` on first start; never log its password.

    From ``ERRAND_ADMIN_PASSWORD`` when set; otherwise a random one, written to
    ``ERRAND_ADMIN_PASSWORD_FILE`` (readable by the service's user only) — the log says
    where, not what.
    """
    given = settings.admin_password
    created = await container.accounts.ensure_operator(
        password=given.get_secret_value() if given else None
    )
    if created is None:
        return
    user, password = created
    if given is not None:
        log.warning(
            "created the first operator %r with the password from ERRAND_ADMIN_PASSWORD",
            user.username,
        )
        return
    path = write_secret(settings.admin_password_file, password + "\n")
    log.warning(
        "created the first operator %r; its password is in %s (readable by this user only: "
        "sign in with it, then delete the file)",
        user.username,
        path,
    )


def write_secret(path: Path, text: str) -> Path:
    """Write ``text`` to a new file only its owner can read (0600), replacing any old one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as out:
        out.write(text)
    return path.resolve()
