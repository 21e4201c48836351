"""The delivery history through the API: filters, the cursor, refusals and the CSV export."""

from __future__ import annotations

import csv
import io
from datetime import timedelta
from typing import Any

import pytest

from tests.api.conftest import Api
from tests.unit.scheduler.queue_contract import run_module

Headers = dict[str, str]


async def submit(api: Api, headers: Headers, **body: Any) -> dict[str, Any]:
    payload = {"from_room": "room2", "to_room": "room1", "due_in_s": 600, **body}
    response = await api.client.post("/api/deliveries", json=payload, headers=headers)
    assert response.status_code == 201, response.text
    result: dict[str, Any] = response.json()
    return result


async def ids(api: Api, headers: Headers, **params: Any) -> list[int]:
    response = await api.client.get("/api/deliveries", params=params, headers=headers)
    assert response.status_code == 200, response.text
    return [d["id"] for d in response.json()["data"]]


async def test_filters_search_and_cursor(
    api: Api, alice: Headers, bob: Headers, operator: Headers
) -> None:
    start = api.clock.now()
    a1 = (await submit(api, alice, note="Blue folder"))["id"]
    api.clock.advance(120)
    a2 = (await submit(api, alice, from_room="room3", to_room="room4"))["id"]
    b3 = (await submit(api, bob, note="blue mug"))["id"]
    api.clock.advance(120)
    a4 = (await submit(api, alice, from_room="room3", to_room="room1"))["id"]

    assert await ids(api, alice) == [a4, a2, a1]
    assert await ids(api, operator) == [a4, b3, a2, a1]
    assert await ids(api, alice, from_room="room3") == [a4, a2]
    assert await ids(api, operator, to_room="room1") == [a4, b3, a1]
    since = (start + timedelta(seconds=60)).isoformat()
    until = (start + timedelta(seconds=180)).isoformat()
    assert await ids(api, operator, since=since, until=until) == [b3, a2]
    assert await ids(api, alice, q="blue") == [a1]  # never bob's note
    assert await ids(api, bob, q="BLUE") == [b3]
    assert await ids(api, alice, status="cancelled") == []

    first = (await api.client.get("/api/deliveries?limit=2", headers=operator)).json()
    assert [d["id"] for d in first["data"]] == [a4, b3] and first["next_cursor"] == b3
    second = (await api.client.get(f"/api/deliveries?limit=2&cursor={b3}", headers=operator)).json()
    assert [d["id"] for d in second["data"]] == [a2, a1] and second["next_cursor"] is None


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"from_room": "narnia"}, "from_room"),
        ({"to_room": "room9"}, "to_room"),
        ({"status": "lost"}, "status"),
        ({"since": "yesterday"}, "since"),
        ({"since": "2026-01-01T10:00:00"}, "since"),
        ({"since": "2026-01-02T00:00:00Z", "until": "2026-01-01T00:00:00Z"}, "until"),
        ({"q": ""}, "q"),
        ({"q": "x" * 501}, "q"),
        ({"cursor": "0"}, "cursor"),
    ],
)
async def test_bad_filters_are_422_with_the_field(
    api: Api, alice: Headers, params: dict[str, str], field: str
) -> None:
    for path in ("/api/deliveries", "/api/deliveries.csv"):
        response = await api.client.get(path, params=params, headers=alice)
        assert response.status_code == 422, response.text
        assert response.json()["detail"][0]["loc"][-1] == field


async def test_finished_delivery_shows_when_it_arrived_and_how_early(
    api: Api, alice: Headers
) -> None:
    created = await submit(api, alice, command="go", from_room=None, to_room="room3")
    # the robot is scripted through the service: two modules, 5 s each
    queue = api.container.robot_queue
    a = await queue.claim("r1", "corridor", lease_s=3600)
    room: str | None = "corridor"
    while a is not None:
        api.clock.advance(5)
        a, room = await run_module(queue, a, room)
    (done,) = (await api.client.get("/api/deliveries", headers=alice)).json()["data"]
    assert done["id"] == created["id"] and done["status"] == "done"
    assert done["delivered_at"] == done["finished_at"]
    assert done["lateness_s"] == -590.0  # due in 600 s, there after 10 s
    assert done["picked_up_at"] is None


async def test_csv_export_holds_what_the_filter_shows(
    api: Api, alice: Headers, bob: Headers, operator: Headers
) -> None:
    await submit(api, alice, note="=HYPERLINK(evil)")
    await submit(api, alice, from_room="room4", to_room="room3")
    await submit(api, bob)

    def rows(response: Any) -> list[dict[str, str]]:
        assert response.status_code == 200, response.text
        assert response.headers["content-type"].startswith("text/csv")
        assert "attachment" in response.headers["content-disposition"]
        return list(csv.DictReader(io.StringIO(response.text)))

    mine = rows(await api.client.get("/api/deliveries.csv", headers=alice))
    assert [r["owner"] for r in mine] == ["alice", "alice"]
    assert mine[1]["note"] == "'=HYPERLINK(evil)"  # a spreadsheet shows it as text
    assert mine[0]["from_room"] == "room4" and mine[0]["delivered_at"] == ""
    everyone = rows(await api.client.get("/api/deliveries.csv", headers=operator))
    assert sorted(r["owner"] for r in everyone) == ["alice", "alice", "bob"]
    narrowed = rows(await api.client.get("/api/deliveries.csv?to_room=room1", headers=operator))
    assert sorted(r["owner"] for r in narrowed) == ["alice", "bob"]
    unsigned = await api.client.get("/api/deliveries.csv")
    assert unsigned.status_code == 401
