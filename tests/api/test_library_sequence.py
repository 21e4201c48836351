"""``GET /api/library/{command}/sequence``: a command's modules for a pair of rooms, filled in
by the server as the planner fills them (the dashboard draws others' routes from it)."""

from __future__ import annotations

from typing import Any

from tests.api.conftest import Api

Headers = dict[str, str]


async def sequence(api: Api, headers: Headers, command: str, **rooms: str) -> Any:
    return await api.client.get(f"/api/library/{command}/sequence", params=rooms, headers=headers)


async def test_deliver_is_expanded_for_the_rooms_asked(api: Api, alice: Headers) -> None:
    answer = await sequence(api, alice, "deliver", from_room="room2", to_room="room4")
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert (body["command"], body["version"]) == ("deliver", 1)
    assert [s["name"] for s in body["sequence"]] == ["pick_up", "drop_off"]
    modules = [
        (m["module"], m["params"], m["state"]) for s in body["sequence"] for m in s["modules"]
    ]
    assert modules == [
        ("navigate", {}, "pending"),
        ("go_to_room", {"room": "room2"}, "pending"),
        ("find_object", {}, "pending"),
        ("navigate", {}, "pending"),
        ("go_to_room", {"room": "room4"}, "pending"),
        ("release_object", {}, "pending"),
    ]


async def test_it_matches_the_plan_of_a_real_delivery(
    api: Api, alice: Headers, bob: Headers
) -> None:
    body = {"from_room": "room3", "to_room": "room1", "due_in_s": 600}
    created = (await api.client.post("/api/deliveries", json=body, headers=alice)).json()
    # bob may not read alice's delivery, but may ask what such a delivery runs
    assert (
        await api.client.get(f"/api/deliveries/{created['id']}", headers=bob)
    ).status_code == 404
    answer = (await sequence(api, bob, "deliver", from_room="room3", to_room="room1")).json()
    planned = [(m["module"], m["params"]) for s in created["sequence"] for m in s["modules"]]
    assert [(m["module"], m["params"]) for s in answer["sequence"] for m in s["modules"]] == planned


async def test_the_newest_version_is_expanded(api: Api, operator: Headers, alice: Headers) -> None:
    definition = {
        "subtasks": [
            {
                "name": "go",
                "modules": [
                    {"module": "navigate", "params": {}},
                    {"module": "go_to_room", "params": {"room": "room3"}},
                    {"module": "go_to_room", "params": {"room": "$to"}},
                ],
            }
        ]
    }
    put = await api.client.put("/api/library/go", json={"definition": definition}, headers=operator)
    assert put.status_code == 200, put.text
    body = (await sequence(api, alice, "go", to_room="room1")).json()
    assert body["version"] == 2 and body["from_room"] is None
    rooms = [m["params"].get("room") for m in body["sequence"][0]["modules"]]
    assert rooms == [None, "room3", "room1"]


async def test_bad_questions_get_a_4xx_naming_the_field(api: Api, alice: Headers) -> None:
    cases = [
        ({"command": "fly", "to_room": "room1"}, 404, ["path", "command"]),
        (
            {"command": "deliver", "from_room": "attic", "to_room": "room1"},
            422,
            ["query", "from_room"],
        ),
        ({"command": "deliver", "to_room": "cellar"}, 422, ["query", "to_room"]),
        ({"command": "deliver", "to_room": "room1"}, 422, ["query", "from_room"]),
        ({"command": "deliver"}, 422, ["query", "to_room"]),
    ]
    for query, status, loc in cases:
        command = query.pop("command")
        answer = await sequence(api, alice, command, **query)
        assert answer.status_code == status, (command, query, answer.text)
        assert answer.json()["detail"][0]["loc"] == loc, answer.text
    assert (await api.client.get("/api/library/deliver/sequence?to_room=room1")).status_code == 401


async def test_the_module_catalogue_is_served(api: Api, alice: Headers) -> None:
    # the dashboard draws routes from it instead of a copy of the module names
    answer = await api.client.get("/api/modules", headers=alice)
    assert answer.status_code == 200, answer.text
    body = answer.json()
    by_name = {m["name"]: m for m in body["data"]}
    assert body["count"] == 7 == len(by_name)
    assert by_name["go_to_room"] == {
        "name": "go_to_room",
        "params": ["room"],
        "grip_delta": 0,
        "ends": "room_param",
        "plannable": True,
        "reflex": False,
    }
    assert (by_name["find_object"]["grip_delta"], by_name["release_object"]["grip_delta"]) == (
        1,
        -1,
    )
    assert [n for n, m in by_name.items() if m["reflex"]] == ["avoid_obstacles"]
    assert [n for n, m in by_name.items() if not m["plannable"]] == [
        "avoid_obstacles",
        "park",
        "recover",
    ]
    assert (await api.client.get("/api/modules")).status_code == 401
