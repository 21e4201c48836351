"""Rooms, the map geometry, doors and the simulation speed."""

from __future__ import annotations

from tests.api.conftest import Api


async def test_rooms_list_colours_and_open_doors(api: Api, alice: dict[str, str]) -> None:
    response = await api.client.get("/api/rooms", headers=alice)
    assert response.status_code == 200
    rooms = {
        r["name"]: (r["display_name"], r["colour"], r["door_open"]) for r in response.json()["data"]
    }
    assert rooms == {
        "room1": ("Mail room", "red", True),
        "room2": ("Kitchen", "green", True),
        "room3": ("Meeting room", "blue", True),
        "room4": ("Print room", "yellow", True),
    }


async def test_world_geometry_is_drawable(api: Api, alice: dict[str, str]) -> None:
    body = (await api.client.get("/api/world", headers=alice)).json()
    assert len(body["doors"]) == 4 and len(body["lights"]) == 4
    assert {r["kind"] for r in body["regions"]} == {"room", "corridor"}
    assert {r["name"]: r["display_name"] for r in body["regions"]}["room3"] == "Meeting room"
    assert len(body["walls"]) >= 10
    width, height = body["size"]
    for wall in body["walls"]:
        for x, y in (wall["a"], wall["b"]):
            assert 0 <= x <= width and 0 <= y <= height


async def test_operator_closes_a_door_members_cannot(
    api: Api, operator: dict[str, str], alice: dict[str, str]
) -> None:
    refused = await api.client.post("/api/world/doors/room1", json={"open": False}, headers=alice)
    assert refused.status_code == 403
    closed = await api.client.post("/api/world/doors/room1", json={"open": False}, headers=operator)
    assert closed.status_code == 200 and closed.json()["door_open"] is False
    rooms = (await api.client.get("/api/rooms", headers=alice)).json()["data"]
    assert [r["door_open"] for r in rooms if r["name"] == "room1"] == [False]
    world = (await api.client.get("/api/world", headers=alice)).json()
    assert [d["open"] for d in world["doors"] if d["room"] == "room1"] == [False]


async def test_unknown_room_or_bad_body(api: Api, operator: dict[str, str]) -> None:
    unknown = await api.client.post("/api/world/doors/attic", json={"open": True}, headers=operator)
    assert unknown.status_code == 404
    assert "room1, room2, room3, room4" in unknown.json()["detail"][0]["msg"]
    bad = await api.client.post("/api/world/doors/room1", json={"open": "maybe"}, headers=operator)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "open"]


async def test_speed_is_operator_set_and_bounded(
    api: Api, operator: dict[str, str], alice: dict[str, str]
) -> None:
    assert (await api.client.get("/api/world/speed", headers=alice)).json() == {"speed": 1.0}
    assert (
        await api.client.put("/api/world/speed", json={"speed": 0}, headers=alice)
    ).status_code == 403
    assert (
        await api.client.put("/api/world/speed", json={"speed": -1}, headers=operator)
    ).status_code == 422
    ok = await api.client.put("/api/world/speed", json={"speed": 4}, headers=operator)
    assert ok.json() == {"speed": 4.0}
    assert (await api.client.get("/api/world/speed", headers=alice)).json() == {"speed": 4.0}
