"""``GET /healthz`` tells whether the service can work: database reachable, schema at head."""

from __future__ import annotations

import httpx
from asgi_lifespan import LifespanManager

from app.core.config import Settings
from app.db import migrate
from app.main import create_app


async def _get_health(settings: Settings) -> httpx.Response:
    app = create_app(settings)
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120) as manager:
        transport = httpx.ASGITransport(app=manager.app)
        async with httpx.AsyncClient(transport=transport, base_url="http://errand") as client:
            return await client.get("/healthz")


async def test_ok_on_a_migrated_database(database_url: str) -> None:
    response = await _get_health(Settings(database_url=database_url, run_worker=False))
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "ok"
    assert body["schema_revision"] == body["head_revision"] == migrate.head_revision()


async def test_degraded_when_schema_is_behind(database_url: str) -> None:
    app = create_app(Settings(database_url=database_url, run_worker=False))
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120) as manager:
        migrate.downgrade(database_url, "base")  # the schema goes away under a running app
        transport = httpx.ASGITransport(app=manager.app)
        async with httpx.AsyncClient(transport=transport, base_url="http://errand") as client:
            response = await client.get("/healthz")
    assert response.status_code == 503
    body = response.json()
    assert (body["status"], body["database"], body["schema_revision"]) == (
        "degraded",
        "outdated",
        None,
    )


async def test_first_start_creates_one_operator(database_url: str) -> None:
    settings = Settings(
        database_url=database_url, admin_password="correct-horse-battery", run_worker=False
    )
    for _ in range(2):  # a second start must not create another
        app = create_app(settings)
        async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120):
            container = app.state.container
            users = await container.accounts.list_users()
    assert [(u.username, u.role.value) for u in users] == [("admin", "operator")]
    user = await _authenticate(database_url, "admin", "correct-horse-battery")
    assert user is not None


async def _authenticate(url: str, name: str, password: str) -> object:
    from app import bootstrap

    container = bootstrap.build(Settings(database_url=url))
    try:
        return await container.accounts.authenticate(name, password)
    finally:
        await container.close()
