"""The service: ``create_app(settings)`` is the FastAPI application of ``errand serve``.

Its lifespan builds the process through :mod:`app.bootstrap` (the services, and the
robot workers when ``run_worker`` is on), starts the live feed and the change listener,
and tears everything down again.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI

from app import __version__, bootstrap
from app.api.errors import install_error_handlers
from app.api.limits import BodySizeLimit
from app.api.queue_cache import QueueCache
from app.api.routes import auth, deliveries, events, health, queue, robots, users, world
from app.api.routes.web import mount_dashboard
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
        admin_password = settings.admin_password
        created = await container.accounts.ensure_operator(
            password=admin_password.get_secret_value() if admin_password else None
        )
        if created is not None:
            user, password = created
            log.warning(
                "created the first operator: sign in as %r with password %r "
                "(change it, or add users with `errand users add`)",
                user.username,
                password,
            )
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
        if settings.run_worker:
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
    )
    app.state.queue_cache = QueueCache()
    install_error_handlers(app)
    app.add_middleware(BodySizeLimit)
    for router in (
        health.router,
        auth.router,
        users.router,
        deliveries.router,
        queue.router,
        robots.router,
        world.router,
        events.router,
    ):
        app.include_router(router)
    mount_dashboard(app)
    return app
