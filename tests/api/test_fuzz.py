"""Property-based fuzzing of the whole OpenAPI document (schemathesis), as two members.

Every operation gets generated requests, valid and invalid; every answer must be no 5xx,
conform to the documented schema and status codes, and invalid input must be refused
with a 4xx.  The server is real (uvicorn on 127.0.0.1, SQLite), so what is checked is
what a client gets.
"""

from __future__ import annotations

import itertools
import os
import socket
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import httpx
import pytest
import schemathesis
import uvicorn
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import positive_data_acceptance

from app.core.config import Settings
from app.db import migrate
from app.main import create_app
from tests.api.conftest import ADMIN_PASSWORD

TURNS = itertools.count()

GO_SOMEWHERE = {"subtasks": [{"name": "go", "modules": [{"module": "navigate"}]}]}

# Streams never end and sign-out would revoke the fuzzer's own token.
NOT_FUZZED = ("/api/events", "/api/auth/logout")


@dataclass
class LiveServer:
    base_url: str
    member: dict[str, str]
    other_member: dict[str, str]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    url = f"sqlite+aiosqlite:///{tmp_path_factory.mktemp('fuzz') / 'fuzz.db'}"
    migrate.upgrade(url)
    port = _free_port()
    app = create_app(Settings(database_url=url, admin_password=ADMIN_PASSWORD, run_worker=False))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, name="fuzz-server", daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    try:
        with httpx.Client(base_url=base, timeout=60) as client:
            for _ in range(2400):  # bounded: 120 s (a busy machine)
                try:
                    if client.get("/healthz").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                threading.Event().wait(0.05)
            admin = _sign_in(client, "admin", ADMIN_PASSWORD)
            for name in ("member_a", "member_b"):
                client.post(
                    "/api/users",
                    json={"username": name, "password": f"{name}-password"},
                    headers=admin,
                ).raise_for_status()
            a = _sign_in(client, "member_a", "member_a-password")
            b = _sign_in(client, "member_b", "member_b-password")
        yield LiveServer(base, a, b)
    finally:
        server.should_exit = True
        thread.join(timeout=20)


def _sign_in(client: httpx.Client, name: str, password: str) -> dict[str, str]:
    r = client.post("/api/auth/token", data={"username": name, "password": password})
    r.raise_for_status()
    return {"Authorization": f"Bearer {r.json()['access_token']}"}


# The same examples every run, so that a run of the suite cannot fail by the luck of the draw;
# ERRAND_FUZZ_EXPLORE=1 draws new ones (how the window bug of GET /api/stats was found).
DERANDOMIZE = os.environ.get("ERRAND_FUZZ_EXPLORE") != "1"

# The document is static: read it from the app itself (no database needed for that).
schema = schemathesis.openapi.from_dict(create_app(Settings(run_worker=False)).openapi())
for _path in NOT_FUZZED:
    schema = schema.exclude(path=_path)


@schema.parametrize()
@settings(
    max_examples=30,
    deadline=None,
    derandomize=DERANDOMIZE,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
def test_no_5xx_and_every_answer_matches_the_schema(
    case: schemathesis.Case, live_server: LiveServer
) -> None:
    # A schema-valid request may still break a domain rule (a deadline in the past, a room
    # the world has not), so "valid must be accepted" is not a property of this API.
    # Two members take turns, so both tokens meet every operation's generated input.
    member = live_server.member if next(TURNS) % 2 == 0 else live_server.other_member
    case.call_and_validate(
        base_url=live_server.base_url,
        headers=member,
        excluded_checks=[positive_data_acceptance],
    )


def test_member_a_never_touches_member_bs_delivery(live_server: LiveServer) -> None:
    """Whatever A sends to B's delivery, A gets no 2xx and B's note never shows."""
    with httpx.Client(base_url=live_server.base_url, headers=live_server.other_member) as b:
        created = b.post(
            "/api/deliveries",
            json={"from_room": "room3", "to_room": "room4", "due_in_s": 900, "note": "B's"},
        )
        created.raise_for_status()
        d = int(created.json()["id"])
    with httpx.Client(base_url=live_server.base_url, headers=live_server.member) as client:
        answers = [
            client.get(f"/api/deliveries/{d}"),
            client.post(f"/api/deliveries/{d}/feedback", json={"kind": "critical"}),
            client.post(f"/api/deliveries/{d}/feedback", json={"kind": "wait"}),
            client.post(f"/api/deliveries/{d}/cancel"),
            client.post(f"/api/deliveries/{d}/sequence", json={"definition": GO_SOMEWHERE}),
            client.get("/api/deliveries"),
            client.get("/api/deliveries?mine=false"),
            client.get("/api/queue"),
        ]
    assert [a.status_code for a in answers[:5]] == [404] * 5
    assert all("B's" not in a.text for a in answers)
    with httpx.Client(base_url=live_server.base_url, headers=live_server.other_member) as b:
        still = b.get(f"/api/deliveries/{d}").json()
    assert still["status"] == "queued" and still["feedback"] is None


def test_oversized_bodies_are_refused_cleanly(live_server: LiveServer) -> None:
    big = "x" * 2_000_000
    with httpx.Client(base_url=live_server.base_url, headers=live_server.member) as client:
        r = client.post(
            "/api/deliveries",
            json={"from_room": "room2", "to_room": "room1", "due_in_s": 60, "note": big},
        )
    assert r.status_code == 413
    assert r.json()["detail"][0]["type"] == "too_large"


# Any JSON, nested up to 40 levels, in every place of a definition: the library and
# sequence routes answer 4xx, never 5xx (the document's own shapes are fuzzed above).
JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=40,
)
DEFINITIONS = st.one_of(
    JSON_VALUES,
    st.fixed_dictionaries({"subtasks": JSON_VALUES}),
    st.fixed_dictionaries(
        {
            "subtasks": st.lists(
                st.fixed_dictionaries({"name": JSON_VALUES, "modules": JSON_VALUES}), max_size=3
            )
        }
    ),
    st.fixed_dictionaries(
        {
            "subtasks": st.lists(
                st.fixed_dictionaries(
                    {
                        "name": st.just("s"),
                        "modules": st.lists(
                            st.fixed_dictionaries({"module": JSON_VALUES, "params": JSON_VALUES}),
                            min_size=1,
                            max_size=3,
                        ),
                    }
                ),
                min_size=1,
                max_size=2,
            )
        }
    ),
)


@given(definition=DEFINITIONS)
@settings(
    max_examples=60,
    deadline=None,
    derandomize=DERANDOMIZE,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
def test_nested_definitions_never_cause_a_5xx(live_server: LiveServer, definition: object) -> None:
    member = live_server.member if next(TURNS) % 2 == 0 else live_server.other_member
    with httpx.Client(base_url=live_server.base_url, headers=member, timeout=30) as client:
        mine = client.post(
            "/api/deliveries",
            json={
                "command": "fetch_tea",
                "from_room": "room2",
                "to_room": "room1",
                "due_in_s": 900,
            },
        )
        assert mine.status_code in (201, 429), mine.text
        target = mine.json()["id"] if mine.status_code == 201 else 1
        answers = [
            client.post(f"/api/deliveries/{target}/sequence", json={"definition": definition}),
            client.put("/api/library/tea", json={"definition": definition}),
        ]
        if mine.status_code == 201:
            client.post(f"/api/deliveries/{target}/cancel")
    for answer in answers:
        assert answer.status_code < 500, answer.text
