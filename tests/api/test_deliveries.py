"""Submitting and steering deliveries through the API, as members and operators."""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import Any

import pytest
from sqlalchemy import func, select

from app.db.tables import DeliveryEventRow, DeliveryRow
from app.scheduler.views import DoorBlocked
from tests.api.conftest import Api
from tests.unit.scheduler.support import succeeded

Headers = dict[str, str]


async def submit(api: Api, headers: Headers, **body: Any) -> dict[str, Any]:
    payload = {"from_room": "room2", "to_room": "room1", "due_in_s": 600, **body}
    response = await api.client.post("/api/deliveries", json=payload, headers=headers)
    assert response.status_code == 201, response.text
    result: dict[str, Any] = response.json()
    return result


async def count_rows(api: Api) -> tuple[int, int]:
    async with api.container.db.read_session() as session:
        deliveries = await session.scalar(select(func.count()).select_from(DeliveryRow))
        events = await session.scalar(select(func.count()).select_from(DeliveryEventRow))
    return int(deliveries or 0), int(events or 0)


async def test_submit_shows_plan_priority_and_position(api: Api, alice: Headers) -> None:
    created = await submit(api, alice, note="the blue folder")
    assert created["status"] == "queued" and created["owner"] == "alice"
    assert created["position"] == 1 and created["dispatch"] == "ready"
    assert [s["name"] for s in created["sequence"]] == ["pick_up", "drop_off"]
    modules = [m["module"] for s in created["sequence"] for m in s["modules"]]
    assert modules == [
        "navigate",
        "go_to_room",
        "find_object",
        "navigate",
        "go_to_room",
        "release_object",
    ]
    p = created["priority"]
    assert p["total"] == pytest.approx(p["deadline"] + p["order"] + p["location"] + p["feedback"])
    detail = (await api.client.get(f"/api/deliveries/{created['id']}", headers=alice)).json()
    assert detail["note"] == "the blue folder"
    assert [e["kind"] for e in detail["events"]][:2] == ["submitted", "planned"]


async def test_rfc3339_deadline_and_due_in_are_equivalent(api: Api, alice: Headers) -> None:
    deadline = (api.clock.now() + timedelta(minutes=10)).isoformat()
    a = await submit(api, alice, due_in_s=None, deadline=deadline)
    b = await submit(api, alice, due_in_s=600)
    assert a["deadline"] == b["deadline"]


@pytest.mark.parametrize(
    ("body", "field", "needle"),
    [
        ({"from_room": "attic"}, "from_room", "room1, room2, room3, room4"),
        ({"to_room": "cellar"}, "to_room", "valid"),
        ({"from_room": "room1", "to_room": "room1"}, "to_room", "differ"),
        ({"due_in_s": None, "deadline": "2020-01-01T00:00:00Z"}, "deadline", "future"),
        ({"due_in_s": None, "deadline": "2026-01-01T09:00:00"}, "deadline", "timezone"),
        ({"due_in_s": 10**9}, "due_in_s", "less than or equal"),
        ({"due_in_s": -5}, "due_in_s", "greater than"),
        ({"due_in_s": None}, "body", "exactly one"),
        ({"deadline": "2030-01-01T00:00:00Z"}, "body", "exactly one"),
        ({"note": "x" * 501}, "note", "at most 500"),
        ({"command": "Fly!"}, "command", "pattern"),
        ({"colour": "red"}, "colour", "Extra inputs"),
    ],
)
async def test_bad_submissions_are_422_naming_the_field_and_write_nothing(
    api: Api, alice: Headers, body: dict[str, Any], field: str, needle: str
) -> None:
    before = await count_rows(api)
    payload = {"from_room": "room2", "to_room": "room1", "due_in_s": 600, **body}
    payload = {k: v for k, v in payload.items() if v is not None}
    response = await api.client.post("/api/deliveries", json=payload, headers=alice)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"][0]
    assert detail["loc"][-1] == field or (field == "body" and detail["loc"] == ["body"])
    assert needle.lower() in detail["msg"].lower(), detail
    assert await count_rows(api) == before


async def test_malformed_json_is_422(api: Api, alice: Headers) -> None:
    response = await api.client.post(
        "/api/deliveries",
        content=b'{"from_room": "room2",',
        headers={**alice, "content-type": "application/json"},
    )
    assert response.status_code == 422
    assert response.json()["detail"][0]["type"] == "json_invalid"


async def test_authorisation_matrix(
    api: Api, alice: Headers, bob: Headers, operator: Headers
) -> None:
    mine = await submit(api, alice, note="alice's secret")
    path = f"/api/deliveries/{mine['id']}"
    anonymous: Headers = {}

    # detail
    assert (await api.client.get(path, headers=alice)).status_code == 200
    assert (await api.client.get(path, headers=bob)).status_code == 404
    assert (await api.client.get(path, headers=operator)).status_code == 200
    assert (await api.client.get(path, headers=anonymous)).status_code == 401
    # a missing id looks exactly like someone else's
    missing = (await api.client.get("/api/deliveries/999999", headers=bob)).json()
    hidden = (await api.client.get(path, headers=bob)).json()
    assert (
        missing["detail"][0]["msg"].replace("999999", str(mine["id"]))
        == (hidden["detail"][0]["msg"])
    )
    assert missing["detail"][0]["loc"] == hidden["detail"][0]["loc"] == ["path", "delivery_id"]

    # feedback and cancel
    for action, body in (("feedback", {"kind": "minor"}), ("cancel", None)):
        assert (
            await api.client.post(f"{path}/{action}", json=body, headers=bob)
        ).status_code == 404
        assert (
            await api.client.post(f"{path}/{action}", json=body, headers=anonymous)
        ).status_code == 401
    assert (
        await api.client.post(f"{path}/feedback", json={"kind": "critical"}, headers=operator)
    ).status_code == 200

    # lists: bob sees nothing of alice's; the queue shows the item without the note
    assert (await api.client.get("/api/deliveries", headers=bob)).json()["count"] == 0
    queue = (await api.client.get("/api/queue", headers=bob)).json()
    assert [(q["owner"], q["mine"]) for q in queue["data"]] == [("alice", False)]
    assert "alice's secret" not in str(queue)
    assert (await api.client.get("/api/deliveries", headers=operator)).json()["count"] == 1

    # operator-only resources
    for method, url, body in (
        ("post", "/api/users", {"username": "eve", "password": "eve-password"}),
        ("get", "/api/users", None),
        ("put", "/api/library/deliver", {"definition": {"subtasks": []}}),
        ("post", "/api/world/doors/room1", {"open": False}),
    ):
        kwargs: dict[str, Any] = {"json": body} if body is not None else {}
        assert (await getattr(api.client, method)(url, headers=bob, **kwargs)).status_code == 403
        assert (
            await getattr(api.client, method)(url, headers=anonymous, **kwargs)
        ).status_code == 401


async def test_critical_jumps_the_queue_and_minor_sinks(
    api: Api, alice: Headers, bob: Headers
) -> None:
    first = await submit(api, alice, due_in_s=300)
    second = await submit(api, bob, from_room="room3", to_room="room4", due_in_s=3000)
    third = await submit(api, bob, from_room="room4", to_room="room2", due_in_s=3000)

    async def order() -> list[int]:
        queue = (await api.client.get("/api/queue", headers=alice)).json()["data"]
        return [q["id"] for q in queue]

    assert await order() == [first["id"], second["id"], third["id"]]
    critical = await api.client.post(
        f"/api/deliveries/{third['id']}/feedback", json={"kind": "critical"}, headers=bob
    )
    assert critical.status_code == 200 and critical.json()["position"] == 1
    assert await order() == [third["id"], first["id"], second["id"]]
    await api.client.post(
        f"/api/deliveries/{first['id']}/feedback", json={"kind": "minor"}, headers=alice
    )
    assert await order() == [third["id"], second["id"], first["id"]]
    detail = (await api.client.get(f"/api/deliveries/{third['id']}", headers=bob)).json()
    assert detail["priority"]["feedback"] > 0 and "feedback" in [
        e["kind"] for e in detail["events"]
    ]


async def test_wait_holds_then_critical_releases(api: Api, alice: Headers) -> None:
    d = await submit(api, alice)
    held = await api.client.post(
        f"/api/deliveries/{d['id']}/feedback", json={"kind": "wait"}, headers=alice
    )
    assert held.json()["status"] == "waiting" and held.json()["dispatch"] == "held"
    released = await api.client.post(
        f"/api/deliveries/{d['id']}/feedback", json={"kind": "critical"}, headers=alice
    )
    assert released.json()["status"] == "queued"


async def test_finished_tasks_refuse_feedback_and_second_cancel(api: Api, alice: Headers) -> None:
    d = await submit(api, alice)
    path = f"/api/deliveries/{d['id']}"
    assert (await api.client.post(f"{path}/cancel", headers=alice)).json()["status"] == "cancelled"
    again = await api.client.post(f"{path}/cancel", headers=alice)
    assert again.status_code == 409
    feedback = await api.client.post(f"{path}/feedback", json={"kind": "wait"}, headers=alice)
    assert feedback.status_code == 409
    unknown_kind = await api.client.post(f"{path}/feedback", json={"kind": "urgent"}, headers=alice)
    assert unknown_kind.status_code == 422 and unknown_kind.json()["detail"][0]["loc"] == [
        "body",
        "kind",
    ]


async def test_unknown_command_asks_its_user_then_plans(
    api: Api, alice: Headers, operator: Headers
) -> None:
    d = await submit(api, alice, command="fetch_coffee")
    assert d["status"] == "needs_input" and d["dispatch"] == "needs_input"
    definition = {
        "subtasks": [
            {
                "name": "fetch",
                "modules": [
                    {"module": "navigate", "params": {}},
                    {"module": "go_to_room", "params": {"room": "$from"}},
                    {"module": "find_object", "params": {}},
                ],
            },
            {
                "name": "bring",
                "modules": [
                    {"module": "navigate", "params": {}},
                    {"module": "go_to_room", "params": {"room": "$to"}},
                    {"module": "release_object", "params": {}},
                ],
            },
        ]
    }
    bad = await api.client.post(
        f"/api/deliveries/{d['id']}/sequence",
        json={"definition": {"subtasks": [{"name": "x", "modules": [{"module": "fly"}]}]}},
        headers=alice,
    )
    assert bad.status_code == 422
    planned = await api.client.post(
        f"/api/deliveries/{d['id']}/sequence", json={"definition": definition}, headers=alice
    )
    assert planned.status_code == 200 and planned.json()["status"] == "queued"
    library = (await api.client.get("/api/library", headers=alice)).json()["data"]
    assert {e["command"]: e["version"] for e in library} == {
        "deliver": 1,
        "go": 1,
        "fetch_coffee": 1,
    }
    # the next such task is planned at once from the extended library
    assert (await submit(api, alice, command="fetch_coffee"))["status"] == "queued"


async def test_library_versions(api: Api, operator: Headers, alice: Headers) -> None:
    library = (await api.client.get("/api/library", headers=alice)).json()["data"]
    deliver = next(e for e in library if e["command"] == "deliver")
    updated = await api.client.put(
        "/api/library/deliver",
        json={"definition": deliver["definition"], "reason": "same, re-saved"},
        headers=operator,
    )
    assert updated.status_code == 200 and updated.json()["version"] == 2
    broken = await api.client.put(
        "/api/library/deliver", json={"definition": {"subtasks": "no"}}, headers=operator
    )
    assert broken.status_code == 422


async def test_mine_and_status_filters(api: Api, alice: Headers, operator: Headers) -> None:
    a = await submit(api, alice)
    await submit(api, operator, from_room="room3", to_room="room4")
    await api.client.post(f"/api/deliveries/{a['id']}/cancel", headers=alice)
    mine = (await api.client.get("/api/deliveries?mine=true", headers=operator)).json()
    assert [d["owner"] for d in mine["data"]] == ["admin"]
    cancelled = (await api.client.get("/api/deliveries?status=cancelled", headers=operator)).json()
    assert [d["id"] for d in cancelled["data"]] == [a["id"]]
    bad = await api.client.get("/api/deliveries?status=lost", headers=operator)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "status"]


async def test_eta_is_unknown_until_planned_then_rfc3339_in_plan_order(
    api: Api, alice: Headers
) -> None:
    first = await submit(api, alice, from_room="room2", to_room="room1", due_in_s=600)
    later = await submit(api, alice, from_room="room1", to_room="room3", due_in_s=7200)
    assert first["eta"] == {"pickup_at": None, "delivered_at": None}
    # a robot in the corridor claims: optimise mode plans the open work
    assignment = await api.container.robot_queue.claim("r1", "corridor")
    assert assignment is not None and assignment.delivery_id == first["id"]
    etas = {}
    for d in (first, later):
        response = await api.client.get(f"/api/deliveries/{d['id']}", headers=alice)
        assert response.status_code == 200
        eta = response.json()["eta"]
        pickup = datetime.fromisoformat(eta["pickup_at"])
        delivered = datetime.fromisoformat(eta["delivered_at"])
        assert "T" in eta["delivered_at"] and pickup.tzinfo is not None
        assert api.clock.now() < pickup < delivered
        etas[d["id"]] = delivered
    assert etas[first["id"]] < etas[later["id"]]
    listed = await api.client.get("/api/deliveries?mine=true", headers=alice)
    by_id = {d["id"]: d["eta"] for d in listed.json()["data"]}
    assert datetime.fromisoformat(by_id[later["id"]]["delivered_at"]) == etas[later["id"]]


async def test_a_delivery_set_aside_at_a_closed_door_says_so_until_the_door_opens(
    api: Api, alice: Headers, operator: Headers
) -> None:
    d = await submit(api, alice, from_room="room1", to_room="room2", due_in_s=600)
    door = "/api/world/doors/room1"
    assert (await api.client.post(door, json={"open": False}, headers=operator)).status_code == 200
    queue = api.container.robot_queue
    a = await queue.claim("r1", "corridor")
    assert a is not None and a.delivery_id == d["id"] and a.module == "navigate"
    directive = await queue.report(
        "r1", a.delivery_id, a.lease_token, succeeded(a, steps=50, start="corridor", end=None)
    )
    a = directive.assignment
    assert a is not None and a.module == "go_to_room" and a.params["room"] == "room1"
    since = api.clock.now() - timedelta(seconds=120)
    directive = await queue.report(
        "r1", a.delivery_id, a.lease_token, DoorBlocked("room1", since, None)
    )
    assert directive.assignment is None  # nothing else to do, and not this one again
    path = f"/api/deliveries/{d['id']}"
    body = (await api.client.get(path, headers=alice)).json()
    assert body["status"] == "queued"
    assert body["status_text"] == "set aside: room1's door is closed"
    (aside,) = [e for e in body["events"] if e["kind"] == "set_aside"]
    assert aside["data"]["room"] == "room1"
    assert await queue.claim("r2", "corridor") is None
    assert (await api.client.post(door, json={"open": True}, headers=operator)).status_code == 200
    body = (await api.client.get(path, headers=alice)).json()
    assert body["status_text"] != "set aside: room1's door is closed"
    again = await queue.claim("r2", "corridor")
    assert again is not None and again.delivery_id == d["id"]
