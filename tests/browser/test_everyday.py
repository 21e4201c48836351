"""Everyday use in a real browser: the history, notices, accounts, rooms and statistics."""

from __future__ import annotations

import csv
import json
import re
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import expect

from tests.browser.conftest import ADMIN, PHONE, Api, Pages, screenshot
from tests.browser.test_dashboard import empty_queue

pytestmark = pytest.mark.browser
__all__ = ["empty_queue"]  # the autouse fixture: each test leaves an empty queue

DONE_TIMEOUT_S = 120.0


FINAL = ("done", "failed", "cancelled")


def wait_finished(api: Api, user: tuple[str, str], delivery_id: int) -> str:
    """The delivery's final status, told by the live feed (within ``DONE_TIMEOUT_S``).

    Subscribes first, then reads the status once: a change after that reaches the feed as
    a queue event of the delivery, on which the status is read again.  No polling.
    """

    def status() -> str:
        return str(api.call("GET", f"/api/deliveries/{delivery_id}", user).json()["status"])

    deadline = time.monotonic() + DONE_TIMEOUT_S
    headers = {"Authorization": f"Bearer {api.token(*user)}"}
    timeout = httpx.Timeout(30.0, read=DONE_TIMEOUT_S)
    with (
        httpx.Client(base_url=api.client.base_url, timeout=timeout) as client,
        client.stream("GET", "/api/events", headers=headers) as feed,
    ):
        feed.raise_for_status()
        now = status()
        lines = feed.iter_lines()
        while now not in FINAL and time.monotonic() < deadline:
            line = next(lines, None)
            if line is None:  # the server ended the feed
                break
            if line.startswith("data:"):
                data = json.loads(line[5:])
                if isinstance(data, dict) and data.get("delivery_id") == delivery_id:
                    now = status()
    if now not in FINAL:
        pytest.fail(f"delivery {delivery_id} did not finish in {DONE_TIMEOUT_S} s ({now})")
    return now


def test_history_filters_show_arrival_and_download_as_csv(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api, tmp_path: Path
) -> None:
    member = make_user()
    other = make_user()

    def post(user: tuple[str, str], **body: object) -> int:
        answer = api.call("POST", "/api/deliveries", user, json={"due_in_s": 1800, **body})
        return int(answer.json()["id"])

    api.call("PUT", "/api/world/speed", ADMIN, json={"speed": 0})
    done_id = 0
    for attempt in range(2):  # the mapless robot may fail one; see test_a_delivery_reaches_done
        done_id = post(member, command="go", to_room="room3", note=f"errand {attempt}")
        if wait_finished(api, member, done_id) == "done":
            break
    else:
        pytest.fail("the robot finished no go to room3")
    api.call("PUT", "/api/world/speed", ADMIN, json={"speed": 1})
    folder = post(member, from_room="room2", to_room="room1", note="the blue folder")
    pen = post(member, from_room="room4", to_room="room1", note="red pen")
    api.call("POST", f"/api/deliveries/{pen}/cancel", member)
    post(other, from_room="room2", to_room="room1", note="the blue folder too")

    page = pages.signed_in(member)
    history = page.locator("#history-rows")
    expect(history.locator(f"tr[data-id='{done_id}']")).to_contain_text(re.compile("on time by"))
    expect(history.locator(f"tr[data-id='{done_id}'] .h-delivered")).not_to_have_text("—")

    form = page.locator("#history-form")
    form.get_by_label("To", exact=True).select_option("room1")
    form.get_by_role("button", name="Show").click()
    expect(history.locator("tr")).to_have_count(2)  # never the other member's
    form.get_by_label("Text in my notes").fill("FOLDER")
    form.get_by_role("button", name="Show").click()
    expect(history.locator("tr")).to_have_count(1)
    expect(history.locator("tr").first).to_have_attribute("data-id", str(folder))
    form.get_by_label("Text in my notes").fill("")
    form.get_by_label("Status").select_option("cancelled")
    form.get_by_role("button", name="Show").click()
    expect(history.locator("tr")).to_have_count(1)
    expect(history.locator("tr").first).to_have_attribute("data-id", str(pen))

    form.get_by_label("Status").select_option("")
    form.get_by_role("button", name="Show").click()
    expect(history.locator("tr")).to_have_count(2)
    with page.expect_download() as download:
        form.get_by_role("button", name="Download CSV").click()
    saved = tmp_path / "history.csv"
    download.value.save_as(saved)
    rows = list(csv.DictReader(saved.read_text(encoding="utf-8").splitlines()))
    assert sorted(int(r["id"]) for r in rows) == sorted([folder, pen])
    assert {r["to_room"] for r in rows} == {"room1"}
    screenshot(page, "history-view")


def test_a_member_changes_their_password(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api
) -> None:
    name, password = make_user()
    page = pages.signed_in((name, password))
    page.get_by_role("button", name="Password").click()
    dialog = page.locator("#password-dialog")
    pages.allow("422")  # the refused first try, on purpose
    dialog.get_by_label("Current password").fill("not my password")
    dialog.get_by_label("New password").fill("amber-window-river-7")
    dialog.get_by_role("button", name="Change password").click()
    expect(dialog.locator("[data-error-for=current]")).to_contain_text("not your current")
    dialog.get_by_label("Current password").fill(password)
    dialog.get_by_role("button", name="Change password").click()
    expect(dialog).to_be_hidden()
    expect(page.locator("#log")).to_contain_text("password changed")
    old = api.client.post("/api/auth/token", data={"username": name, "password": password})
    assert old.status_code == 401
    new = {"username": name, "password": "amber-window-river-7"}
    assert api.client.post("/api/auth/token", data=new).status_code == 200
    expect(page.locator("#whoami-name")).to_have_text(name)  # this page stays signed in


def test_an_operator_disables_a_user_whose_open_page_signs_out(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    member = make_user()
    member_page = pages.signed_in(member)
    operator = pages.signed_in(make_user("operator"))
    row = operator.locator(f"#users-rows tr[data-user='{member[0]}']")
    expect(row).to_have_attribute("data-active", "true")
    pages.allow("401")  # the member page's refused requests once it is disabled
    row.get_by_role("button", name="Disable").click()
    expect(row).to_have_attribute("data-active", "false")
    expect(member_page.locator("#signin-view")).to_be_visible(timeout=10_000)
    screenshot(operator, "operator-users")
    row.get_by_role("button", name="Enable").click()
    expect(row).to_have_attribute("data-active", "true")


def test_rooms_have_names_and_a_click_on_the_map_picks_from_and_to(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user())
    form = page.locator("#submit-form")
    expect(form.get_by_label("From", exact=True).locator("option[value=room1]")).to_have_text(
        "room1 (Mail room), red door"
    )

    def click_room(x_mm: float, y_mm: float) -> None:
        x, y = page.evaluate(f"() => window.errand.map.toCanvas({x_mm}, {y_mm})")
        page.locator("#map").click(position={"x": x, "y": y})

    click_room(1050, 250)  # inside room4
    expect(form.get_by_label("From", exact=True)).to_have_value("room4")
    expect(page.locator("#submit-pick")).to_contain_text("room4 (Print room)")
    click_room(450, 1050)  # inside room1
    expect(form.get_by_label("To", exact=True)).to_have_value("room1")
    with page.expect_response(lambda r: r.url.endswith("/api/deliveries")) as answer:
        form.get_by_role("button", name="Submit delivery").click()
    assert answer.value.status == 201
    row = page.locator(f"#queue-list li[data-id='{answer.value.json()['id']}']")
    expect(row).to_contain_text("room4 (Print room) → room1 (Mail room)")
    # the log shows one kind when asked
    page.locator("#log-filter").select_option("queue")
    expect(page.locator("#log li.log-queue").first).to_be_visible()
    assert page.locator("#log li:visible:not(.log-queue)").count() == 0


def test_small_fixes_form_errors_go_and_phone_rows_show_the_destination(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user(), viewport=PHONE)
    form = page.locator("#submit-form")
    form.get_by_label("minutes from now").fill("0")
    form.get_by_role("button", name="Submit delivery").click()
    error = form.locator("[data-error-for=due_in_s]")
    expect(error).to_contain_text("minutes above 0")
    page.locator("#history-form").get_by_role("button", name="Show").click()  # a later action
    expect(error).to_have_text("")
    form.get_by_label("minutes from now").fill("20")
    with page.expect_response(lambda r: r.url.endswith("/api/deliveries")) as answer:
        form.get_by_role("button", name="Submit delivery").click()
    delivery_id = answer.value.json()["id"]
    what = page.locator(f"#queue-list li[data-id='{delivery_id}'] .q-what")
    expect(what).to_contain_text("→ room1 (Mail room)")
    cut = what.evaluate("el => el.scrollWidth > el.clientWidth + 1")
    assert not cut, "the queue row cuts off its destination on a phone"
    # my deliveries has no scroll box of its own that could hide an open delivery
    overflow = page.locator("#mine-list").evaluate("el => getComputedStyle(el).overflowY")
    assert overflow == "visible"
    screenshot(page, "phone-view")


def test_toasts_tell_of_a_door_that_holds_the_robot_up_and_of_the_delivery(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api
) -> None:
    member = make_user()
    page = pages.signed_in(member)
    operator = pages.signed_in(make_user("operator"))
    # A room the robot is not in, so that it has to pass that room's door: an earlier
    # test may have left it in any room (a delivery to its own room is done at once).
    robot = api.call("GET", "/api/robots", ADMIN).json()["data"][0]
    here = {robot["believed_room"], robot["true_room"]}
    target = next(room for room in ("room3", "room1", "room4", "room2") if room not in here)
    api.call("POST", f"/api/world/doors/{target}", ADMIN, json={"open": False})
    api.call("PUT", "/api/world/speed", ADMIN, json={"speed": 0})
    answer = api.call(
        "POST",
        "/api/deliveries",
        member,
        json={"command": "go", "to_room": target, "due_in_s": 1800},
    )
    delivery_id = answer.json()["id"]
    stalled = page.locator(f".toast[data-type=stalled][data-id='{delivery_id}']")
    # generous bounds: the robot may still be finishing earlier tests' deliveries
    expect(stalled).to_contain_text(f"{target}'s closed door", timeout=120_000)
    # the operators hear of it too
    expect(operator.locator(f".toast[data-type=stalled][data-id='{delivery_id}']")).to_be_visible(
        timeout=30_000
    )
    screenshot(page, "notice-toast", full_page=False)
    api.call("POST", f"/api/world/doors/{target}", ADMIN, json={"open": True})
    assert wait_finished(api, member, delivery_id) == "done"
    delivered = page.locator(f".toast[data-type=delivered][data-id='{delivery_id}']")
    expect(delivered).to_contain_text(f"delivered to {target}", timeout=30_000)


def test_the_statistics_view_draws_its_charts_from_the_data(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api
) -> None:
    member = make_user()
    for to_room in ("room3", "room3", "room4"):
        api.call(
            "POST",
            "/api/deliveries",
            member,
            json={"command": "go", "to_room": to_room, "due_in_s": 900},
        )
    page = pages.signed_in(member)
    page.locator("#stats-form").get_by_role("button", name="Refresh").click()
    stats = api.call("GET", "/api/stats", member).json()
    expect(page.locator("#stat-counts")).to_have_text(
        f"{stats['submitted']} / {stats['delivered']} / {stats['failed']}"
    )
    bars = page.locator("#stats-pairs svg rect.chart-bar")
    expect(bars).to_have_count(min(8, len(stats["room_pairs"])))
    # the longest bar is the most frequent pair, and the bars are drawn to scale
    widths = [float(bars.nth(i).get_attribute("width") or 0) for i in range(bars.count())]
    counts = [p["count"] for p in stats["room_pairs"][: len(widths)]]
    assert widths == sorted(widths, reverse=True) and widths[0] > 0
    assert abs(widths[-1] / widths[0] - counts[-1] / counts[0]) < 0.02
    expect(page.locator("#stats-robots svg rect").first).to_be_visible()
    page.locator("#stats-title").scroll_into_view_if_needed()
    screenshot(page, "statistics-view", full_page=False)


def test_plain_language_status_and_why_with_the_formulas_behind_details(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api
) -> None:
    member = make_user()
    page = pages.signed_in(member)
    first = api.call(
        "POST",
        "/api/deliveries",
        member,
        json={"from_room": "room2", "to_room": "room1", "due_in_s": 3000},
    ).json()["id"]
    second = api.call(
        "POST",
        "/api/deliveries",
        member,
        json={"from_room": "room4", "to_room": "room3", "due_in_s": 300},
    ).json()["id"]
    mine = page.locator(f"#mine-list li[data-id='{first}'] .mine-status")
    expect(mine).to_have_text(
        re.compile(
            r"next for the robot|in the queue, \d+\w\w in line|on its way to room2 to pick up"
        )
    )
    row = page.locator(f"#queue-list li[data-id='{second}']")
    row.get_by_role("button").first.click()
    sentence = row.locator(".why-sentence")
    expect(sentence).to_have_text(re.compile(r"^\d+(st|nd|rd|th): "))
    details = row.locator("details.why-details")
    expect(details.locator("table.terms")).to_be_hidden()  # the formulas wait behind "details"
    details.locator("summary").click()
    expect(details.locator("table.terms")).to_be_visible()
    expect(details).to_contain_text("Deadline")
    # the sentence is the server's, word for word
    queue = api.call("GET", "/api/queue", member).json()["data"]
    expected = next(q["position_reason"] for q in queue if q["id"] == second)
    expect(sentence).to_have_text(expected)
    screenshot(page, "plain-language", full_page=False)
