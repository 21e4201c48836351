"""Remembered tokens: signing out ends a token at once, account changes within seconds.

Resolved tokens are remembered for ``TOKEN_CACHE_S`` seconds; these tests change the
real database behind the service's back (as another process or an administrator would)
and check what the API then answers.
"""

from __future__ import annotations

import asyncio
from datetime import datetime, timedelta

from sqlalchemy import delete, func, select, update

from app.accounts.service import TOKEN_CACHE_S
from app.core.roles import Role
from app.db.tables import DeliveryRow, TokenRow, UserRow
from tests.api.conftest import Api

Headers = dict[str, str]
BODY = {"from_room": "room2", "to_room": "room1", "due_in_s": 600}


async def deliveries_stored(api: Api) -> int:
    async with api.container.db.read_session() as session:
        return int(await session.scalar(select(func.count()).select_from(DeliveryRow)) or 0)


async def use(api: Api, headers: Headers, times: int = 3) -> None:
    """Make the service remember the token."""
    for _ in range(times):
        assert (await api.client.get("/api/me", headers=headers)).status_code == 200


async def test_sign_out_ends_a_remembered_token_at_once(api: Api, alice: Headers) -> None:
    await use(api, alice)
    assert (await api.client.post("/api/auth/logout", headers=alice)).status_code == 204
    assert (await api.client.get("/api/me", headers=alice)).status_code == 401
    refused = await api.client.post("/api/deliveries", json=BODY, headers=alice)
    assert refused.status_code == 401
    assert refused.json()["detail"][0]["loc"] == ["header", "Authorization"]
    assert await deliveries_stored(api) == 0


async def test_sign_out_during_a_burst_leaves_the_token_dead(api: Api, alice: Headers) -> None:
    answers = await asyncio.gather(
        *(api.client.get("/api/me", headers=alice) for _ in range(20)),
        api.client.post("/api/auth/logout", headers=alice),
    )
    assert answers[-1].status_code == 204
    assert {a.status_code for a in answers[:-1]} <= {200, 401}
    for _ in range(3):
        assert (await api.client.get("/api/me", headers=alice)).status_code == 401


async def test_revoked_elsewhere_deactivated_or_deleted_accounts_stop_within_the_cache_time(
    api: Api, alice: Headers, bob: Headers
) -> None:
    carol = await api.add_user("carol")
    dave = await api.add_user("dave")
    for headers in (alice, bob, carol, dave):
        await use(api, headers)
    async with api.container.db.session.begin() as session:
        await session.execute(
            update(UserRow).where(UserRow.username == "alice").values(is_active=False)
        )
        bob_id = select(UserRow.id).where(UserRow.username == "bob").scalar_subquery()
        await session.execute(delete(TokenRow).where(TokenRow.user_id == bob_id))
        await session.execute(delete(UserRow).where(UserRow.username == "bob"))
        await session.execute(
            update(TokenRow)
            .where(
                TokenRow.user_id
                == select(UserRow.id).where(UserRow.username == "carol").scalar_subquery()
            )
            .values(revoked_at=api.clock.now())
        )

    api.clock.advance(TOKEN_CACHE_S)
    for headers in (alice, bob, carol):
        assert (await api.client.get("/api/me", headers=headers)).status_code == 401
        refused = await api.client.post("/api/deliveries", json=BODY, headers=headers)
        assert refused.status_code == 401
    assert await deliveries_stored(api) == 0
    # the account nobody touched goes on working
    accepted = await api.client.post("/api/deliveries", json=BODY, headers=dave)
    assert accepted.status_code == 201 and accepted.json()["owner"] == "dave"
    assert await deliveries_stored(api) == 1


async def test_a_new_role_applies_within_the_cache_time(api: Api, alice: Headers) -> None:
    assert (await api.client.get("/api/users", headers=alice)).status_code == 403
    async with api.container.db.session.begin() as session:
        await session.execute(
            update(UserRow).where(UserRow.username == "alice").values(role=Role.OPERATOR)
        )
    api.clock.advance(TOKEN_CACHE_S)
    assert (await api.client.get("/api/me", headers=alice)).json()["role"] == "operator"
    assert (await api.client.get("/api/users", headers=alice)).status_code == 200


async def test_a_remembered_token_still_expires_on_time(api: Api, alice: Headers) -> None:
    async with api.container.db.read_session() as session:
        expires_at = await session.scalar(select(TokenRow.expires_at))
    assert isinstance(expires_at, datetime)
    api.clock.set(expires_at - timedelta(seconds=TOKEN_CACHE_S / 2))
    await use(api, alice)  # remembered, but not past the token's expiry
    api.clock.set(expires_at)
    assert (await api.client.get("/api/me", headers=alice)).status_code == 401


async def test_a_burst_of_first_requests_all_get_through(api: Api, alice: Headers) -> None:
    api.clock.advance(TOKEN_CACHE_S)  # nothing remembered
    answers = await asyncio.gather(
        *(api.client.post("/api/deliveries", json=BODY, headers=alice) for _ in range(24))
    )
    assert [a.status_code for a in answers] == [201] * 24
    assert {a.json()["owner"] for a in answers} == {"alice"}
    assert sorted(a.json()["id"] for a in answers) == list(range(1, 25))
    assert await deliveries_stored(api) == 24
