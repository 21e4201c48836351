"""Signing in and out, tokens, roles, and the sign-in throttle."""

from __future__ import annotations

import httpx
from sqlalchemy import func, select

from app.db.tables import TokenRow, UserRow
from tests.api.conftest import ADMIN_PASSWORD, Api


async def test_sign_in_then_me(api: Api) -> None:
    headers = await api.sign_in("admin", ADMIN_PASSWORD)
    response = await api.client.get("/api/me", headers=headers)
    assert response.status_code == 200
    assert response.json()["username"] == "admin" and response.json()["role"] == "operator"


async def test_wrong_password_is_401_and_names_no_user(api: Api) -> None:
    wrong = await api.client.post(
        "/api/auth/token", data={"username": "admin", "password": "nope-nope"}
    )
    missing = await api.client.post(
        "/api/auth/token", data={"username": "ghost", "password": "nope-nope"}
    )
    assert wrong.status_code == missing.status_code == 401
    assert wrong.json() == missing.json()  # the answer does not reveal who exists
    assert wrong.json()["detail"][0]["loc"] == ["body", "password"]


async def test_tokens_are_stored_hashed_and_expire(api: Api) -> None:
    headers = await api.sign_in("admin", ADMIN_PASSWORD)
    token = headers["Authorization"].removeprefix("Bearer ")
    async with api.container.db.read_session() as session:
        stored = list(await session.scalars(select(TokenRow.token_hash)))
    assert token not in stored and len(stored) == 1 and len(stored[0]) == 64

    api.clock.advance(api.container.settings.token_ttl_s + 1)
    response = await api.client.get("/api/me", headers=headers)
    assert response.status_code == 401
    assert response.headers["www-authenticate"] == "Bearer"


async def test_sign_out_revokes_the_token(api: Api, alice: dict[str, str]) -> None:
    assert (await api.client.get("/api/me", headers=alice)).status_code == 200
    assert (await api.client.post("/api/auth/logout", headers=alice)).status_code == 204
    assert (await api.client.get("/api/me", headers=alice)).status_code == 401
    assert (await api.client.post("/api/auth/logout", headers=alice)).status_code == 401


async def test_no_token_or_garbage_token_is_401(api: Api) -> None:
    assert (await api.client.get("/api/me")).status_code == 401
    garbage = {"Authorization": "Bearer not-a-token"}
    assert (await api.client.get("/api/me", headers=garbage)).status_code == 401


async def test_failed_sign_ins_are_delayed_per_name_and_address(
    api: Api, alice: dict[str, str]
) -> None:
    codes = []
    for _ in range(8):
        r = await api.client.post(
            "/api/auth/token", data={"username": "alice", "password": "guess-guess"}
        )
        codes.append(r.status_code)
    assert codes == [401] * 5 + [429] * 3
    last = await api.client.post(
        "/api/auth/token", data={"username": "alice", "password": "alice-password"}
    )
    assert last.status_code == 429  # from this address, the right password waits briefly
    assert int(last.headers["retry-after"]) == 1
    # from another address, alice is never kept out
    transport = httpx.ASGITransport(app=api.app, client=("10.1.2.3", 5000))
    async with httpx.AsyncClient(transport=transport, base_url="http://errand") as office:
        elsewhere = await office.post(
            "/api/auth/token", data={"username": "alice", "password": "alice-password"}
        )
    assert elsewhere.status_code == 200
    # another name is not affected
    assert (
        await api.client.post(
            "/api/auth/token", data={"username": "admin", "password": ADMIN_PASSWORD}
        )
    ).status_code == 200


async def test_operator_creates_users_members_cannot(
    api: Api, operator: dict[str, str], alice: dict[str, str]
) -> None:
    body = {"username": "carol", "password": "carol-password", "role": "member"}
    assert (await api.client.post("/api/users", json=body, headers=alice)).status_code == 403
    created = await api.client.post(
        "/api/users", json={**body, "home_room": "room2"}, headers=operator
    )
    assert created.status_code == 201 and created.json()["home_room"] == "room2"
    again = await api.client.post("/api/users", json=body, headers=operator)
    assert again.status_code == 409 and again.json()["detail"][0]["loc"] == ["body", "username"]
    assert (await api.sign_in("carol", "carol-password"))["Authorization"].startswith("Bearer ")
    listing = await api.client.get("/api/users", headers=operator)
    assert [u["username"] for u in listing.json()["data"]] == ["admin", "alice", "carol"]
    assert (await api.client.get("/api/users", headers=alice)).status_code == 403


async def test_bad_user_bodies_are_422_with_the_field_and_write_nothing(
    api: Api, operator: dict[str, str]
) -> None:
    cases = [
        ({"username": "x", "password": "long-enough"}, "username"),
        ({"username": "dave", "password": "short"}, "password"),
        ({"username": "dave", "password": "long-enough", "role": "king"}, "role"),
        ({"username": "dave", "password": "long-enough", "home_room": "attic"}, "home_room"),
        ({"username": "dave", "password": "long-enough", "extra": 1}, "extra"),
    ]
    for body, field in cases:
        r = await api.client.post("/api/users", json=body, headers=operator)
        assert r.status_code == 422, (body, r.text)
        assert r.json()["detail"][0]["loc"][-1] == field, r.json()
    malformed = await api.client.post(
        "/api/users", content=b"{not json", headers={**operator, "content-type": "application/json"}
    )
    assert malformed.status_code == 422
    async with api.container.db.read_session() as session:
        assert await session.scalar(select(func.count()).select_from(UserRow)) == 1
