"""A user's write wakes the robot workers of the process at once; nothing else does.

The rule lives behind the services (the users' queue writes through a waking store, the
office service wakes after a door or speed change), so every route that changes what
the robots should do wakes them, and a refused or read-only request does not.

SQLite only: on PostgreSQL every process also wakes on the database's NOTIFY after any
committed event (docs/DEPLOY.md), which arrives when it arrives and would blur these
exact counts.
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.api.conftest import Api


@pytest.fixture
def backend() -> str:
    return "sqlite"  # see the module docstring


Headers = dict[str, str]
DEFINITION = {
    "subtasks": [
        {
            "name": "go",
            "modules": [
                {"module": "navigate", "params": {}},
                {"module": "go_to_room", "params": {"room": "$to"}},
            ],
        }
    ]
}


async def _woken(api: Api, method: str, path: str, headers: Headers, **kwargs: Any) -> bool:
    """Whether the request (answered without a 5xx) woke the workers parked in the process."""
    api.container.work_available.clear()
    response = await api.client.request(method, path, headers=headers, **kwargs)
    assert response.status_code < 500, response.text
    return api.container.work_available.is_set()


async def test_each_users_write_wakes_the_workers(
    api: Api, alice: Headers, operator: Headers
) -> None:
    body = {"from_room": "room2", "to_room": "room1", "due_in_s": 600}
    api.container.work_available.clear()
    created = await api.client.post("/api/deliveries", json=body, headers=alice)
    assert created.status_code == 201
    assert api.container.work_available.is_set()
    first = created.json()["id"]
    second = (await api.client.post("/api/deliveries", json=body, headers=alice)).json()["id"]

    writes = [
        ("POST", f"/api/deliveries/{first}/feedback", alice, {"json": {"kind": "critical"}}),
        ("POST", f"/api/deliveries/{second}/cancel", alice, {}),
        ("PUT", "/api/library/fetch", operator, {"json": {"definition": DEFINITION}}),
        ("POST", "/api/world/doors/room1", operator, {"json": {"open": False}}),
        ("PUT", "/api/world/speed", operator, {"json": {"speed": 3}}),
    ]
    woken = [await _woken(api, m, p, h, **kw) for m, p, h, kw in writes]
    assert woken == [True] * len(writes)


async def test_refused_writes_and_reads_wake_nobody(
    api: Api, alice: Headers, bob: Headers, operator: Headers
) -> None:
    body = {"from_room": "room2", "to_room": "room1", "due_in_s": 600}
    mine = (await api.client.post("/api/deliveries", json=body, headers=alice)).json()["id"]
    await api.client.post(f"/api/deliveries/{mine}/cancel", headers=alice)
    requests = [
        ("POST", f"/api/deliveries/{mine}/feedback", bob, {"json": {"kind": "wait"}}),  # 404
        ("POST", f"/api/deliveries/{mine}/cancel", alice, {}),  # 409: already cancelled
        ("POST", "/api/deliveries", alice, {"json": {**body, "due_in_s": -1}}),  # 422
        ("POST", "/api/world/doors/attic", operator, {"json": {"open": False}}),  # 404
        ("GET", "/api/queue", alice, {}),
        ("GET", f"/api/deliveries/{mine}", alice, {}),
        ("GET", "/api/library", alice, {}),
    ]
    woken = [await _woken(api, m, p, h, **kw) for m, p, h, kw in requests]
    assert woken == [False] * len(requests)


async def test_a_robots_own_writes_do_not_wake_it(api: Api, alice: Headers) -> None:
    body = {"from_room": "room2", "to_room": "room1", "due_in_s": 600}
    await api.client.post("/api/deliveries", json=body, headers=alice)
    api.container.work_available.clear()
    assignment = await api.container.robot_queue.claim("r1", "corridor")
    assert assignment is not None and assignment.module == "navigate"
    await api.container.robot_queue.heartbeat("r1", assignment.delivery_id, assignment.lease_token)
    assert not api.container.work_available.is_set()
