"""``GET /metrics``: parsed with the client library's own parser, from a running robot."""

from __future__ import annotations

import asyncio
import time

import httpx
import pytest
from asgi_lifespan import LifespanManager
from prometheus_client.parser import text_string_to_metric_families
from pydantic import SecretStr

from app.core.config import Settings
from app.main import create_app
from tests.api.conftest import ADMIN_PASSWORD

pytestmark = pytest.mark.parametrize("backend", ["sqlite"], indirect=True)
TOKEN = "metrics-token-for-tests"


def samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """Every sample: (name, sorted labels) -> value."""
    out = {}
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def value(
    found: dict[tuple[str, tuple[tuple[str, str], ...]], float], name: str, **labels: str
) -> float:
    return found[(name, tuple(sorted(labels.items())))]


async def test_metrics_after_a_delivery_and_who_may_read_them(database_url: str) -> None:
    settings = Settings(
        database_url=database_url,
        admin_password=ADMIN_PASSWORD,
        sim_speed=0,
        metrics_token=SecretStr(TOKEN),
    )
    app = create_app(settings)
    async with LifespanManager(app, startup_timeout=120, shutdown_timeout=120):
        local = httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://e")
        remote = httpx.AsyncClient(
            transport=httpx.ASGITransport(app=app, client=("10.1.2.3", 4000)), base_url="http://e"
        )
        async with local, remote:
            r = await local.post(
                "/api/auth/token", data={"username": "admin", "password": ADMIN_PASSWORD}
            )
            admin = {"Authorization": f"Bearer {r.json()['access_token']}"}
            body = {"command": "go", "to_room": "room3", "due_in_s": 3600}
            created = (await local.post("/api/deliveries", json=body, headers=admin)).json()
            deadline = time.monotonic() + 60
            status = "queued"
            while status not in ("done", "failed") and time.monotonic() < deadline:
                await asyncio.sleep(0.2)
                answer = await local.get(f"/api/deliveries/{created['id']}", headers=admin)
                status = answer.json()["status"]
            assert status == "done", status
            await local.post("/api/deliveries", json=body, headers=admin)  # one more, queued
            for _ in range(100):  # bounded: the robot reports its state at most 10 times a s
                if "errand_simulator_real_time_factor" in (await local.get("/metrics")).text:
                    break
                await asyncio.sleep(0.1)

            scraped = await local.get("/metrics")
            assert scraped.status_code == 200
            assert scraped.headers["content-type"].startswith("text/plain")
            found = samples(scraped.text)
            assert value(found, "errand_deliveries_finished", state="done") == 1
            assert value(found, "errand_deliveries_finished", state="failed") == 0
            assert value(found, "errand_deliveries_on_time_ratio") == 1.0
            depth = sum(value(found, "errand_queue_depth", status=s) for s in ("queued", "active"))
            assert depth == 1
            assert value(found, "errand_planner_decision_seconds_count", call="claim") >= 1
            assert value(found, "errand_planner_decision_seconds_count", call="report") >= 2
            route = {"route": "/api/deliveries/{delivery_id}", "method": "GET", "status": "2xx"}
            assert value(found, "errand_http_request_duration_seconds_count", **route) >= 1
            states = {
                labels: v for (name, labels), v in found.items() if name == "errand_robot_state"
            }
            assert sum(states.values()) == 1  # one robot, in exactly one state
            assert value(found, "errand_simulator_real_time_factor", robot="r1") > 1  # speed 0

            assert (await remote.get("/metrics")).status_code == 403
            wrong = await remote.get("/metrics", headers={"Authorization": "Bearer nope"})
            assert wrong.status_code == 403
            right = await remote.get("/metrics", headers={"Authorization": f"Bearer {TOKEN}"})
            assert right.status_code == 200
            # unknown paths are one label, not one each
            await local.get("/no/such/page/1")
            await local.get("/no/such/page/2")
            found = samples((await local.get("/metrics")).text)
            unmatched = [
                labels
                for (name, labels), _v in found.items()
                if name == "errand_http_request_duration_seconds_count"
                and ("route", "unmatched") in labels
            ]
            assert len(unmatched) == 1
