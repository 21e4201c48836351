"""``GET /api/stats`` over HTTP: a delivered one measured, a bad window refused."""

from __future__ import annotations

from datetime import timedelta

from app.core.robot_state import RobotState, RobotStatus
from tests.api.conftest import Api
from tests.unit.scheduler.queue_contract import run_module

Headers = dict[str, str]


async def test_stats_of_the_last_day(api: Api, alice: Headers) -> None:
    start = api.clock.now()
    robots = api.container.robots
    await robots.save(RobotState("r1", RobotStatus.PARKED, 0), api.clock.now())
    body = {"command": "go", "to_room": "room3", "due_in_s": 600}
    first = (await api.client.post("/api/deliveries", json=body, headers=alice)).json()
    await api.client.post("/api/deliveries", json={**body, "to_room": "room4"}, headers=alice)
    queue = api.container.robot_queue
    a = await queue.claim("r1", "corridor", lease_s=3600)
    await robots.save(RobotState("r1", RobotStatus.WORKING, 1), api.clock.now())
    room: str | None = "corridor"
    while a is not None and a.delivery_id == first["id"]:
        api.clock.advance(5)  # two modules: delivered 10 s after submission
        a, room = await run_module(queue, a, room)
    await robots.save(RobotState("r1", RobotStatus.WORKING, 2), api.clock.now())
    api.clock.advance(120)

    r = await api.client.get("/api/stats", headers=alice)
    assert r.status_code == 200, r.text
    s = r.json()
    assert (s["submitted"], s["delivered"]) == (2, 1)
    assert s["median_delivery_s"] == 10.0 and s["p90_delivery_s"] == 10.0
    assert s["on_time_rate"] == 1.0
    assert s["deliveries_per_hour"] == round(1 / 24, 4)
    pairs = {(p["from_room"], p["to_room"]): p["count"] for p in s["room_pairs"]}
    assert pairs == {(None, "room3"): 1, (None, "room4"): 1}
    (r1,) = s["robots"]
    assert r1["robot_id"] == "r1" and r1["working"] == 1.0 and r1["known_s"] == 130.0

    window = {
        "since": (start + timedelta(hours=1)).isoformat(),
        "until": (start + timedelta(hours=2)).isoformat(),
    }
    empty = (await api.client.get("/api/stats", params=window, headers=alice)).json()
    assert empty["submitted"] == 0 and empty["on_time_rate"] is None


async def test_a_bad_window_is_422_with_its_field(api: Api, alice: Headers) -> None:
    for params, field in (
        ({"since": "2026-01-02T00:00:00Z", "until": "2026-01-01T00:00:00Z"}, "until"),
        ({"since": "2026-01-01T00:00:00"}, "since"),
        ({"until": "tomorrow"}, "until"),
        ({"since": "2020-01-01T00:00:00Z", "until": "2026-01-01T00:00:00Z"}, "since"),
        # the default since (a day before until) would fall before year 1
        ({"until": "0001-01-01T01:01:00+00:00"}, "until"),
    ):
        r = await api.client.get("/api/stats", params=params, headers=alice)
        assert r.status_code == 422, (params, r.text)
        assert r.json()["detail"][0]["loc"][-1] == field
    assert (await api.client.get("/api/stats")).status_code == 401
