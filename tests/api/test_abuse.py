"""What an attacker tries, through the ASGI app on a real database: each answer is the
right 4xx, names the field, changes nothing, and never locks out the real user.

(The sign-in flood and the live feed run against a real server: test_abuse_server.py.)
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import httpx
import pytest
from sqlalchemy import func, select

from app.core.config import PlannerSettings, Settings
from app.core.roles import Role
from app.db.tables import DeliveryEventRow, DeliveryRow, UserRow
from tests.api.conftest import Api

pytestmark = pytest.mark.parametrize("backend", ["sqlite"], indirect=True)

Headers = dict[str, str]
BODY = {"from_room": "room2", "to_room": "room1", "due_in_s": 600}


def client_from(api: Api, address: str) -> httpx.AsyncClient:
    """A client whose requests come from ``address`` (as the server sees the peer)."""
    transport = httpx.ASGITransport(app=api.app, client=(address, 40000))
    return httpx.AsyncClient(transport=transport, base_url="http://errand")


async def sign_in(client: httpx.AsyncClient, name: str, password: str) -> httpx.Response:
    return await client.post("/api/auth/token", data={"username": name, "password": password})


async def counts(api: Api) -> tuple[int, int, int]:
    async with api.container.db.read_session() as session:
        users = await session.scalar(select(func.count()).select_from(UserRow))
        deliveries = await session.scalar(select(func.count()).select_from(DeliveryRow))
        events = await session.scalar(select(func.count()).select_from(DeliveryEventRow))
    return int(users or 0), int(deliveries or 0), int(events or 0)


# --------------------------------------------------------------------- row 2: no race


async def test_concurrent_guesses_cannot_slip_past_the_throttle(api: Api, alice: Headers) -> None:
    attacker = client_from(api, "10.0.0.2")
    guesses = [sign_in(attacker, "alice", f"guess-{i:04d}-xyz") for i in range(39)]
    guesses.insert(20, sign_in(attacker, "alice", "alice-password"))
    answers = await asyncio.gather(*guesses)
    codes = [a.status_code for a in answers]
    checked = codes.count(401) + codes.count(200)
    free = api.container.settings.sign_in.free_failures
    # counted before the check: no more passwords are checked than the free failures
    assert checked <= free, codes
    assert codes.count(429) == 40 - checked
    assert all(a.headers["retry-after"].isdigit() for a in answers if a.status_code == 429)
    now = api.clock.now().timestamp()
    pair, _address = api.container.sign_in_throttle.failures("alice", "10.0.0.2", now)
    assert pair == codes.count(401) <= free
    assert api.container.sign_in_throttle.pending == 0  # every slot was given back


# --------------------------------------------------------------- row 3: no lockout


async def test_guessing_at_a_name_never_locks_its_user_out(api: Api, alice: Headers) -> None:
    attacker = client_from(api, "10.0.0.66")
    office = client_from(api, "10.0.0.7")
    # the attacker keeps guessing at five a minute, for an hour
    codes = []
    for _minute in range(60):
        for i in range(5):
            codes.append((await sign_in(attacker, "alice", f"guess-{i}-wrong")).status_code)
        api.clock.advance(60)
        # the real user, from her own address, signs in at once every time
        assert (await sign_in(office, "alice", "alice-password")).status_code == 200
    assert codes[:5] == [401] * 5 and codes.count(429) > 200  # the attacker is slowed down


async def test_delays_grow_after_the_free_failures_and_the_right_password_then_works(
    api: Api, alice: Headers
) -> None:
    me = client_from(api, "10.0.0.8")
    for _ in range(5):
        assert (await sign_in(me, "alice", "forgot-it-again")).status_code == 401
    # the same name in other letter cases is the same account, and the same count
    assert (await sign_in(me, "ALICE", "forgot-it-again")).status_code == 429
    waits = []
    for _ in range(4):
        refused = await sign_in(me, "alice", "forgot-it-again")
        assert refused.status_code == 429
        waits.append(int(refused.headers["retry-after"]))
        api.clock.advance(waits[-1])
        assert (await sign_in(me, "alice", "forgot-it-again")).status_code == 401
    assert waits == [1, 2, 4, 8]  # doubling, as README and docs/SECURITY.md say
    api.clock.advance(16)
    assert (await sign_in(me, "alice", "alice-password")).status_code == 200
    # a success clears the count: the next mistake costs nothing
    assert (await sign_in(me, "alice", "forgot-it-again")).status_code == 401
    assert (await sign_in(me, "alice", "alice-password")).status_code == 200


async def test_spraying_many_names_from_one_address_is_slowed_down(api: Api) -> None:
    sprayer = client_from(api, "10.0.0.9")
    codes = [(await sign_in(sprayer, f"user{i}", "Winter2026!!")).status_code for i in range(25)]
    per_address = api.container.settings.sign_in.free_failures_per_address
    assert codes[:per_address] == [401] * per_address
    assert codes[per_address + 1 :] == [429] * (25 - per_address - 1)
    other = client_from(api, "10.0.0.10")
    assert (await sign_in(other, "admin", "operator-password")).status_code == 200


# ------------------------------------------------ row 6: malformed library definitions

NESTED: dict[str, Any] = {"module": "navigate"}
for _ in range(200):
    NESTED = {"module": NESTED}


@pytest.mark.parametrize(
    "module",
    [["navigate"], {"name": "navigate"}, NESTED, 7, None, True],
    ids=["list", "object", "200-deep", "number", "null", "bool"],
)
async def test_malformed_definitions_are_422_for_library_and_sequence(
    api: Api, operator: Headers, alice: Headers, module: Any
) -> None:
    created = await api.client.post(
        "/api/deliveries", json={**BODY, "command": "fetch_tea"}, headers=alice
    )
    assert created.status_code == 201 and created.json()["status"] == "needs_input"
    before = await counts(api)
    definition = {"subtasks": [{"name": "go", "modules": [{"module": module, "params": {}}]}]}
    library = await api.client.put(
        "/api/library/tea", json={"definition": definition}, headers=operator
    )
    sequence = await api.client.post(
        f"/api/deliveries/{created.json()['id']}/sequence",
        json={"definition": definition},
        headers=alice,
    )
    for answer in (library, sequence):
        assert answer.status_code == 422, answer.text
        loc = answer.json()["detail"][0]["loc"]
        assert loc[0] == "body" and ("module" in loc or loc == ["body"]), loc
    assert await counts(api) == before


async def test_deeply_nested_json_is_refused_before_parsing(api: Api, alice: Headers) -> None:
    deep = b'{"from_room": ' + b"[" * 30_000 + b"]" * 30_000 + b"}"
    answer = await api.client.post(
        "/api/deliveries", content=deep, headers={**alice, "content-type": "application/json"}
    )
    assert answer.status_code == 422
    assert answer.json()["detail"][0]["type"] == "too_deep"
    # FastAPI reads a body without a content type as JSON: refused the same way
    bare = await api.client.post("/api/deliveries", content=b"[" * 50_000, headers=alice)
    assert bare.status_code == 422 and bare.json()["detail"][0]["type"] == "too_deep"


@pytest.mark.parametrize(
    "name", ["ad\x00min", "admin\udc80", "a" * 65, "x", "Robert'); DROP TABLE users;--"]
)
async def test_impossible_user_names_are_401_like_any_wrong_name(api: Api, name: str) -> None:
    answer = await api.client.post(
        "/api/auth/token",
        content=f"username={quote(name, errors='surrogatepass')}&password=whatever-it-is".encode(),
        headers={"content-type": "application/x-www-form-urlencoded"},
    )
    assert answer.status_code in (401, 429)


# ------------------------------------------------- row 7: bad Last-Event-ID and after


@pytest.mark.parametrize(
    ("query", "headers", "loc"),
    [
        ("", {"Last-Event-ID": "\xb2"}, "Last-Event-ID"),
        ("", {"Last-Event-ID": "1" * 20}, "Last-Event-ID"),
        ("", {"Last-Event-ID": "-3"}, "Last-Event-ID"),
        ("?after=9223372036854775808", {}, "after"),
        ("?after=-1", {}, "after"),
        ("?after=abc", {}, "after"),
    ],
)
async def test_bad_replay_positions_are_422_with_one_log_line_at_most(
    api: Api,
    alice: Headers,
    caplog: pytest.LogCaptureFixture,
    query: str,
    headers: dict[str, str],
    loc: str,
) -> None:
    encoded = {k: v.encode("latin-1") for k, v in headers.items()}
    with caplog.at_level(logging.DEBUG):
        answer = await api.client.get(f"/api/events{query}", headers={**alice, **encoded})
    assert answer.status_code == 422, answer.text
    assert answer.json()["detail"][0]["loc"][-1] == loc
    assert not [r for r in caplog.records if r.exc_info or r.levelno >= logging.ERROR]


# ---------------------------------------------------------- row 9: per-member quota


@pytest.fixture
def api_settings(database_url: str, tmp_path: Path) -> Settings:
    return Settings(
        database_url=database_url,
        admin_password="operator-password",
        run_worker=False,
        admin_password_file=tmp_path / "admin-password",
        planner=PlannerSettings(max_open_per_user=3),
    )


async def test_one_member_cannot_fill_the_queue(
    api: Api, alice: Headers, bob: Headers, operator: Headers
) -> None:
    for _ in range(3):
        assert (
            await api.client.post("/api/deliveries", json=BODY, headers=alice)
        ).status_code == 201
    refused = await api.client.post("/api/deliveries", json=BODY, headers=alice)
    assert refused.status_code == 429
    assert "3 open deliveries" in refused.json()["detail"][0]["msg"]
    assert refused.json()["detail"][0]["type"] == "quota_exceeded"
    assert (await api.client.post("/api/deliveries", json=BODY, headers=bob)).status_code == 201
    for _ in range(4):  # operators are exempt
        answer = await api.client.post("/api/deliveries", json=BODY, headers=operator)
        assert answer.status_code == 201
    mine = (await api.client.get("/api/deliveries?mine=true", headers=alice)).json()
    assert mine["count"] == 3


# ------------------------------------------------ row 11: the newest events, paged


async def test_a_long_history_shows_the_newest_events_and_the_terminal_one(
    api: Api, alice: Headers
) -> None:
    created = (await api.client.post("/api/deliveries", json=BODY, headers=alice)).json()
    url = f"/api/deliveries/{created['id']}"
    for _ in range(150):
        answer = await api.client.post(f"{url}/feedback", json={"kind": "minor"}, headers=alice)
        assert answer.status_code == 200
    assert (await api.client.post(f"{url}/cancel", headers=alice)).status_code == 200
    detail = (await api.client.get(url, headers=alice)).json()
    assert len(detail["events"]) == 100
    assert detail["events"][-1]["kind"] == "cancelled"
    ids = [e["id"] for e in detail["events"]]
    assert ids == sorted(ids)
    seen = list(ids)
    before = detail["events_older"]
    while before is not None:
        page = (await api.client.get(f"{url}?events_before={before}", headers=alice)).json()
        seen = [e["id"] for e in page["events"]] + seen
        before = page["events_older"]
    async with api.container.db.read_session() as session:
        stored = await session.scalar(select(func.count()).select_from(DeliveryEventRow))
    assert len(seen) == len(set(seen)) == stored
    assert (await api.client.get(f"{url}?events_limit=0", headers=alice)).status_code == 422


# ------------------------------------------------------------- row 12: strict bodies


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"due_in_s": True}, "due_in_s"),
        ({"due_in_s": "600"}, "due_in_s"),
        ({"due_in_s": 600.5}, "due_in_s"),
        ({"due_in_s": None, "deadline": 1797000000}, "deadline"),
        ({"due_in_s": None, "deadline": "2030-12-15 10:00:00Z"}, "deadline"),
        ({"due_in_s": None, "deadline": "2030-12-15T10:00:00"}, "deadline"),
        ({"due_in_s": None, "deadline": "2030-02-30T10:00:00Z"}, "deadline"),
        ({"due_in_s": None, "deadline": "tomorrow"}, "deadline"),
        ({"note": "a\x00b"}, "note"),
        ({"note": "bell\x07"}, "note"),
        ({"to_room": ["room1"]}, "to_room"),
        ({"from_room": 2}, "from_room"),
        ({"command": 5}, "command"),
    ],
)
async def test_loose_types_are_422_naming_the_field(
    api: Api, alice: Headers, body: dict[str, Any], field: str
) -> None:
    before = await counts(api)
    payload = {k: v for k, v in {**BODY, **body}.items() if v is not None}
    answer = await api.client.post("/api/deliveries", json=payload, headers=alice)
    assert answer.status_code == 422, answer.text
    assert field in answer.json()["detail"][0]["loc"], answer.json()
    assert await counts(api) == before


async def test_nan_is_refused_as_not_an_integer(api: Api, alice: Headers) -> None:
    raw = b'{"from_room": "room2", "to_room": "room1", "due_in_s": NaN}'
    answer = await api.client.post(
        "/api/deliveries", content=raw, headers={**alice, "content-type": "application/json"}
    )
    assert answer.status_code == 422
    detail = answer.json()["detail"][0]
    assert detail["loc"][-1] == "due_in_s" and "integer" in detail["msg"]


async def test_rfc3339_deadlines_with_offsets_are_accepted(api: Api, alice: Headers) -> None:
    # the test clock stands at 2026-01-01T09:00:00Z
    for deadline in ("2026-01-02T10:00:00Z", "2026-01-02t11:00:00.123456789+01:00"):
        body = {"from_room": "room2", "to_room": "room1", "deadline": deadline}
        answer = await api.client.post("/api/deliveries", json=body, headers=alice)
        assert answer.status_code == 201, answer.text
        assert answer.json()["deadline"].startswith("2026-01-02T10:00:00")


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/api/world/doors/room1", {"open": "yes"}),
        ("/api/world/doors/room1", {"open": 1}),
        ("/api/world/speed", {"speed": True}),
        ("/api/world/speed", {"speed": "2"}),
    ],
)
async def test_operator_bodies_are_strict_too(
    api: Api, operator: Headers, path: str, body: dict[str, Any]
) -> None:
    method = "PUT" if path.endswith("speed") else "POST"
    answer = await api.client.request(method, path, json=body, headers=operator)
    assert answer.status_code == 422, answer.text


# --------------------------------------------------- row 13: 413 however it is sent


async def test_a_chunked_body_over_64_kib_is_413(api: Api, alice: Headers) -> None:
    async def chunks() -> AsyncIterator[bytes]:
        for _ in range(70):
            yield b'{"note": "' + b"x" * 1000 + b'"}'

    answer = await api.client.post(
        "/api/deliveries", content=chunks(), headers={**alice, "content-type": "application/json"}
    )
    assert answer.status_code == 413
    assert answer.json()["detail"][0]["type"] == "too_large"
    form = await api.client.post(
        "/api/auth/token",
        content=chunks(),
        headers={"content-type": "application/x-www-form-urlencoded"},
    )
    assert form.status_code == 413


# ------------------------------------------------------------- row 14: exact Allow


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("DELETE", "/api/deliveries", "GET, POST"),
        ("PUT", "/api/deliveries/1", "GET"),
        ("GET", "/api/deliveries/1/feedback", "POST"),
        ("POST", "/api/queue", "GET"),
        ("DELETE", "/api/library/deliver", "PUT"),
        ("POST", "/api/world/speed", "GET, PUT"),
        ("POST", "/healthz", "GET"),
        ("DELETE", "/", "GET"),
    ],
)
async def test_405_names_exactly_the_allowed_methods(
    api: Api, alice: Headers, method: str, path: str, allow: str
) -> None:
    answer = await api.client.request(method, path, headers=alice)
    assert answer.status_code == 405
    assert answer.headers["allow"] == allow


# -------------------------------------------------------- row 15: security headers


@pytest.mark.parametrize(
    "path", ["/", "/docs", "/js/main.js", "/api/queue", "/healthz", "/api/nothing-here"]
)
async def test_every_answer_carries_the_security_headers(
    api: Api, alice: Headers, path: str
) -> None:
    answer = await api.client.get(path, headers=alice)
    csp = answer.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'none'" in csp
    assert "unsafe-inline" not in csp.split("script-src", 1)[1].split(";", 1)[0]
    assert answer.headers["x-content-type-options"] == "nosniff"
    assert answer.headers["referrer-policy"] == "no-referrer"
    assert answer.headers["x-frame-options"] == "DENY"
    if path.startswith("/api/"):
        assert answer.headers["cache-control"] == "no-store"


async def test_the_api_docs_load_nothing_from_another_origin(api: Api) -> None:
    page = await api.client.get("/docs")
    assert page.status_code == 200
    assert "http://" not in page.text and "https://" not in page.text
    assert "<script>" not in page.text  # no inline script: the policy would block it
    for asset, kind in (
        ("/docs/swagger-ui-bundle.js", "javascript"),
        ("/docs/swagger-ui.css", "css"),
        ("/docs/start.js", "javascript"),
    ):
        answer = await api.client.get(asset)
        assert answer.status_code == 200 and kind in answer.headers["content-type"]
    assert (await api.client.get("/redoc")).status_code == 404


# ------------------------------------------------------- row 16: accounts' rules


@pytest.mark.parametrize(
    "password",
    [" " * 8, " " * 12, "password", "12345678", "password123", "qwertyuiop", "1234567890"],
)
async def test_weak_passwords_are_refused(api: Api, operator: Headers, password: str) -> None:
    before = await counts(api)
    body = {"username": "dave", "password": password}
    answer = await api.client.post("/api/users", json=body, headers=operator)
    assert answer.status_code == 422, answer.text
    assert answer.json()["detail"][0]["loc"][-1] == "password"
    assert await counts(api) == before


async def test_user_names_are_unique_without_regard_to_case(
    api: Api, operator: Headers, alice: Headers
) -> None:
    for name in ("Alice", "ALICE", "alice"):
        body = {"username": name, "password": "another-good-one"}
        answer = await api.client.post("/api/users", json=body, headers=operator)
        assert answer.status_code == 409, answer.text
        assert answer.json()["detail"][0]["loc"] == ["body", "username"]
    # signing in is without regard to case too
    assert (await sign_in(api.client, "ALICE", "alice-password")).status_code == 200
    with pytest.raises(Exception, match="already taken"):
        await api.container.accounts.create_user("aLiCe", "yet-another-one", Role.MEMBER)


# --------------------------------------------- row 4 (in part): no password in the log


async def test_a_generated_admin_password_is_never_logged(
    database_url: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from asgi_lifespan import LifespanManager

    from app.main import create_app

    file = tmp_path / "secrets" / "admin-password"
    settings = Settings(database_url=database_url, run_worker=False, admin_password_file=file)
    with caplog.at_level(logging.DEBUG):
        async with LifespanManager(create_app(settings), startup_timeout=120, shutdown_timeout=120):
            pass
    password = file.read_text().strip()
    assert len(password) >= 16 and file.stat().st_mode & 0o777 == 0o600
    assert password not in caplog.text
    assert str(file) in caplog.text  # the log says where, not what
