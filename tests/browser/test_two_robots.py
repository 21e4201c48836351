"""The dashboard with two robots: each on the map in its own colour, the panel switching.

A server of its own, on the two-robot office (its embedded fleet drives both robots),
at real-time speed so that both robots are seen at work.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from playwright.sync_api import Browser, Page, expect

from tests.browser.conftest import (
    ADMIN_PASSWORD,
    Pages,
    Server,
    open_pages,
    running_server,
    screenshot,
)

pytestmark = pytest.mark.browser

WORK_TIMEOUT_MS = 60_000  # both robots claimed a delivery and are driving


@pytest.fixture(scope="module")
def two_robot_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with running_server(
        tmp_path_factory.mktemp("errand-two-robots"),
        {"ERRAND_WORLD": "office-two-robots"},
        unset=("ERRAND_WORLD_URL",),
    ) as running:
        yield running


@pytest.fixture
def pages(browser: Browser, two_robot_server: Server) -> Iterator[Pages]:
    with open_pages(browser, two_robot_server) as opened:
        yield opened


def submit_two(base_url: str) -> list[int]:
    with httpx.Client(
        base_url=base_url, timeout=30, limits=httpx.Limits(max_keepalive_connections=0)
    ) as client:
        r = client.post("/api/auth/token", data={"username": "admin", "password": ADMIN_PASSWORD})
        headers = {"Authorization": f"Bearer {r.json()['access_token']}"}
        ids = []
        for src, dst in (("room3", "room1"), ("room4", "room2")):
            r = client.post(
                "/api/deliveries",
                json={"from_room": src, "to_room": dst, "due_in_s": 1800},
                headers=headers,
            )
            assert r.status_code == 201, r.text
            ids.append(int(r.json()["id"]))
        return ids


def hex_rgb(colour: str) -> list[int]:
    return [int(colour[i : i + 2], 16) for i in (1, 3, 5)]


def task_of(page: Page, robot: str) -> int | None:
    found = page.evaluate("id => window.errand.state.robots.get(id)?.delivery_id ?? null", robot)
    return None if found is None else int(found)


def test_two_robots_each_visible_in_its_colour_and_the_panel_switches(
    pages: Pages, two_robot_server: Server
) -> None:
    page = pages.signed_in(("admin", ADMIN_PASSWORD))
    page.wait_for_function(
        "() => window.errand.map.robotsShown().length === 2", timeout=WORK_TIMEOUT_MS
    )
    ids = submit_two(two_robot_server.base_url)
    # both robots at work, each on its own delivery
    page.wait_for_function(
        """ids => ['r1', 'r2'].every(r => ids.includes(
            window.errand.state.robots.get(r)?.delivery_id))""",
        arg=ids,
        timeout=WORK_TIMEOUT_MS,
    )
    shown = {r["id"]: r for r in page.evaluate("() => window.errand.map.robotsShown()")}
    assert set(shown) == {"r1", "r2"}
    assert shown["r1"]["colour"] != shown["r2"]["colour"]
    # the two markers stand apart, and each is drawn in its own colour
    assert abs(shown["r1"]["x"] - shown["r2"]["x"]) + abs(shown["r1"]["y"] - shown["r2"]["y"]) > 70
    for robot in ("r1", "r2"):
        page.wait_for_function(
            """([id, rgb]) => {
                const px = window.errand.map.sampleRobot(id);
                return px && px.every((v, i) => Math.abs(v - rgb[i]) < 40);
            }""",
            arg=[robot, hex_rgb(shown[robot]["colour"])],
        )
    # the queue says which robot holds each delivery
    for robot in ("r1", "r2"):
        badge = page.locator(f"#queue-list .badge.robot[data-robot={robot}]")
        expect(badge).to_have_count(1)
        expect(badge).to_have_text(robot)

    # the panel: the first robot by default, the other one on choosing it
    select = page.locator("#robot-select")
    expect(select).to_be_visible()
    expect(select).to_have_value("r1")
    r1_task, r2_task = task_of(page, "r1"), task_of(page, "r2")
    assert r1_task is not None and r2_task is not None and r1_task != r2_task
    expect(page.locator("#robot-task")).to_contain_text(f"#{r1_task}")
    select.select_option("r2")
    expect(page.locator("#robot-task")).to_contain_text(f"#{r2_task}")
    page.wait_for_function(
        """() => {
            const t = window.errand.state.robots.get('r2');
            return document.getElementById('robot-step').textContent === String(t.step);
        }"""
    )
    expect(page.locator("#robot-route li").first).to_be_visible()
    screenshot(page, "two-robots")
    select.select_option("r1")
    expect(page.locator("#robot-task")).to_contain_text(f"#{r1_task}")
