"""An app on a real migrated database, an HTTP client, and signed-in users."""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass

import httpx
import pytest
from asgi_lifespan import LifespanManager
from fastapi import FastAPI

from app.container import Container
from app.core.clock import ManualClock
from app.core.config import Settings
from app.core.roles import Role
from app.main import create_app

ADMIN_PASSWORD = "operator-password"


@dataclass
class Api:
    """The running app, its container and a client."""

    app: FastAPI
    client: httpx.AsyncClient
    clock: ManualClock

    @property
    def container(self) -> Container:
        container: Container = self.app.state.container
        return container

    async def sign_in(self, username: str, password: str) -> dict[str, str]:
        response = await self.client.post(
            "/api/auth/token", data={"username": username, "password": password}
        )
        assert response.status_code == 200, response.text
        return {"Authorization": f"Bearer {response.json()['access_token']}"}

    async def add_user(self, username: str, role: Role = Role.MEMBER) -> dict[str, str]:
        """Create a user directly and return its auth headers."""
        password = f"{username}-password"
        await self.container.accounts.create_user(username, password, role)
        return await self.sign_in(username, password)


@pytest.fixture
def api_settings(database_url: str) -> Settings:
    return Settings(database_url=database_url, admin_password=ADMIN_PASSWORD, run_worker=False)


@pytest.fixture
async def api(api_settings: Settings, clock: ManualClock) -> AsyncIterator[Api]:
    app = create_app(api_settings, clock=clock)
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://errand") as client:
            yield Api(app, client, clock)


@pytest.fixture
async def operator(api: Api) -> dict[str, str]:
    return await api.sign_in("admin", ADMIN_PASSWORD)


@pytest.fixture
async def alice(api: Api) -> dict[str, str]:
    return await api.add_user("alice")


@pytest.fixture
async def bob(api: Api) -> dict[str, str]:
    return await api.add_user("bob")
