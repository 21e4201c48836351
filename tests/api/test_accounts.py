"""Managing accounts: one's own password, operators enabling, disabling and resetting."""

from __future__ import annotations

from tests.api.conftest import ADMIN_PASSWORD, Api

Headers = dict[str, str]
NEW_PASSWORD = "quiet-harbour-lamp-42"


async def status_of(api: Api, headers: Headers) -> int:
    return (await api.client.get("/api/me", headers=headers)).status_code


async def sign_in_status(api: Api, name: str, password: str) -> int:
    r = await api.client.post("/api/auth/token", data={"username": name, "password": password})
    return r.status_code


async def test_changing_ones_password_signs_out_the_other_sessions(
    api: Api, alice: Headers
) -> None:
    other_session = await api.sign_in("alice", "alice-password")
    refused = [
        ({"current": "not-it-at-all", "new": NEW_PASSWORD}, "current"),
        ({"current": "alice-password", "new": "password123"}, "new"),
        ({"current": "alice-password", "new": "short"}, "new"),
        ({"current": "alice-password"}, "new"),
    ]
    for body, field in refused:
        r = await api.client.put("/api/me/password", json=body, headers=alice)
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"][-1] == field
    assert await status_of(api, other_session) == 200  # nothing changed yet

    body = {"current": "alice-password", "new": NEW_PASSWORD}
    r = await api.client.put("/api/me/password", json=body, headers=alice)
    assert r.status_code == 204, r.text
    assert await status_of(api, alice) == 200  # the session that changed it stays
    assert await status_of(api, other_session) == 401
    assert await sign_in_status(api, "alice", "alice-password") == 401
    assert await sign_in_status(api, "alice", NEW_PASSWORD) == 200


async def test_an_operator_disables_enables_resets_and_promotes(
    api: Api, operator: Headers, alice: Headers, bob: Headers
) -> None:
    listed = (await api.client.get("/api/users", headers=operator)).json()["data"]
    assert {u["username"]: u["active"] for u in listed} == {
        "admin": True,
        "alice": True,
        "bob": True,
    }
    r = await api.client.patch("/api/users/ALICE", json={"active": False}, headers=operator)
    assert r.status_code == 200 and r.json()["active"] is False
    assert await status_of(api, alice) == 401  # at once, not after the token cache
    assert await sign_in_status(api, "alice", "alice-password") == 401
    listed = (await api.client.get("/api/users", headers=operator)).json()["data"]
    assert [u["username"] for u in listed if not u["active"]] == ["alice"]

    r = await api.client.patch("/api/users/alice", json={"active": True}, headers=operator)
    assert r.status_code == 200 and r.json()["active"] is True
    assert await status_of(api, alice) == 401  # disabling revoked the old tokens
    assert await sign_in_status(api, "alice", "alice-password") == 200

    r = await api.client.patch("/api/users/bob", json={"password": NEW_PASSWORD}, headers=operator)
    assert r.status_code == 200, r.text
    assert await status_of(api, bob) == 401
    assert await sign_in_status(api, "bob", "bob-password") == 401
    bob = await api.sign_in("bob", NEW_PASSWORD)

    r = await api.client.patch("/api/users/bob", json={"role": "operator"}, headers=operator)
    assert r.status_code == 200 and r.json()["role"] == "operator"
    assert (await api.client.get("/api/users", headers=bob)).status_code == 200  # at once


REFUSED = [
    ("/api/users/nobody", {"active": False}, 404, "username"),
    ("/api/users/alice", {}, 422, None),
    ("/api/users/alice", {"active": "no"}, 422, "active"),
    ("/api/users/alice", {"role": "king"}, 422, "role"),
    ("/api/users/alice", {"password": "alice1234567"}, 422, "password"),
    ("/api/users/alice", {"active": False, "colour": "red"}, 422, "colour"),
    ("/api/users/admin", {"active": False}, 409, "active"),
    ("/api/users/admin", {"role": "member"}, 409, "role"),
]


async def test_refused_changes_say_why_and_change_nothing(
    api: Api, operator: Headers, alice: Headers
) -> None:
    for path, body, status, field in REFUSED:
        r = await api.client.patch(path, json=body, headers=operator)
        assert r.status_code == status, (path, body, r.text)
        if field is not None:
            assert r.json()["detail"][0]["loc"][-1] == field, (path, body, r.text)
    assert await status_of(api, alice) == 200
    assert await status_of(api, operator) == 200
    assert await sign_in_status(api, "admin", ADMIN_PASSWORD) == 200


async def test_members_manage_no_one(api: Api, alice: Headers, bob: Headers) -> None:
    r = await api.client.patch("/api/users/bob", json={"active": False}, headers=alice)
    assert r.status_code == 403
    assert (await api.client.get("/api/users", headers=alice)).status_code == 403
    assert await status_of(api, bob) == 200
