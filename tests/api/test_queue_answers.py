"""``GET /api/queue`` answers several viewers from one build of the queue."""

from __future__ import annotations

from typing import Any

from tests.api.conftest import Api

Headers = dict[str, str]


async def submit(api: Api, headers: Headers, to_room: str, due_in_s: int) -> int:
    body = {"from_room": "room2", "to_room": to_room, "due_in_s": due_in_s}
    response = await api.client.post("/api/deliveries", json=body, headers=headers)
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


async def queue(api: Api, headers: Headers) -> dict[str, Any]:
    response = await api.client.get("/api/queue", headers=headers)
    assert response.status_code == 200 and response.headers["content-type"] == "application/json"
    answer: dict[str, Any] = response.json()
    return answer


async def test_each_viewer_sees_the_same_queue_with_only_their_own_marked_mine(
    api: Api, operator: Headers, alice: Headers, bob: Headers
) -> None:
    a1 = await submit(api, alice, "room1", 900)
    b1 = await submit(api, bob, "room3", 300)
    a2 = await submit(api, alice, "room4", 600)
    answers = {name: await queue(api, h) for name, h in [("alice", alice), ("bob", bob)]}
    answers["admin"] = await queue(api, operator)

    def without_mine(answer: dict[str, Any]) -> list[dict[str, Any]]:
        return [{k: v for k, v in item.items() if k != "mine"} for item in answer["data"]]

    assert without_mine(answers["alice"]) == without_mine(answers["bob"])
    assert without_mine(answers["bob"]) == without_mine(answers["admin"])
    assert sorted(i["id"] for i in answers["alice"]["data"]) == [a1, b1, a2]
    assert [i["position"] for i in answers["alice"]["data"]] == [1, 2, 3]
    for viewer, answer in answers.items():
        assert [i["mine"] for i in answer["data"]] == [i["owner"] == viewer for i in answer["data"]]
    assert {n: sum(i["mine"] for i in a["data"]) for n, a in answers.items()} == {
        "alice": 2,
        "bob": 1,
        "admin": 0,
    }
    assert all(a["count"] == 3 for a in answers.values())


async def test_a_viewer_sees_a_delivery_as_soon_as_it_is_answered(
    api: Api, alice: Headers, bob: Headers
) -> None:
    assert (await queue(api, bob))["count"] == 0
    for n in range(1, 4):
        new = await submit(api, alice, "room1", 600 + n)
        seen = await queue(api, bob)
        assert seen["count"] == n and seen["data"][-1]["id"] == new
        assert [i["mine"] for i in (await queue(api, alice))["data"]] == [True] * n
