"""The dashboard in a real browser against a real ``errand serve`` with its robot."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator

import pytest
from playwright.sync_api import Page, expect

from tests.browser.conftest import ADMIN, PHONE, Api, Pages, Server, screenshot

pytestmark = pytest.mark.browser

OPEN = ("queued", "waiting", "needs_input", "active")
ROBOT_TIMEOUT_MS = 30_000  # the robot's first telemetry after start-up
DONE_TIMEOUT_MS = 40_000  # one delivery at full speed takes a few seconds


@pytest.fixture(autouse=True)
def empty_queue(api: Api) -> Iterator[None]:
    """Each test leaves an empty queue, the doors open and real-time speed behind."""
    yield
    queue = api.call("GET", "/api/queue", ADMIN).json()["data"]
    headers = {"Authorization": f"Bearer {api.token(*ADMIN)}"}
    # One at a time: the client is not shared across threads.  Some may finish
    # meanwhile, and cancelling a finished one is refused: fine.
    for item in queue:
        if item["status"] in OPEN:
            api.client.post(f"/api/deliveries/{item['id']}/cancel", headers=headers)
    for room in ("room1", "room2", "room3", "room4"):
        api.call("POST", f"/api/world/doors/{room}", ADMIN, json={"open": True})
    api.call("PUT", "/api/world/speed", ADMIN, json={"speed": 1})


def submit(page: Page, from_room: str, to_room: str, *, note: str = "", minutes: int = 30) -> int:
    """Submit a delivery through the form; returns its id."""
    form = page.locator("#submit-form")
    form.get_by_label("From", exact=True).select_option(from_room)
    form.get_by_label("To", exact=True).select_option(to_room)
    form.get_by_label("minutes from now").fill(str(minutes))
    form.get_by_label("Note").fill(note)
    with page.expect_response(
        lambda r: r.url.endswith("/api/deliveries") and r.request.method == "POST"
    ) as answer:
        form.get_by_role("button", name="Submit delivery").click()
    assert answer.value.status == 201, answer.value.text()
    delivery_id = int(answer.value.json()["id"])
    page.locator(f"#mine-list li[data-id='{delivery_id}']").wait_for()
    return delivery_id


def position_of(page: Page, delivery_id: int) -> int:
    return int(
        page.locator(f"#queue-list li[data-id='{delivery_id}']").get_attribute("data-position") or 0
    )


def robot_xy(page: Page) -> tuple[float, float]:
    x, y = page.evaluate("(d => [+d.robotX, +d.robotY])(document.getElementById('map').dataset)")
    return float(x), float(y)


def door_pixels(page: Page, room: str) -> list[list[int]]:
    return page.evaluate("room => window.errand.map.sampleDoor(room)", room)


def is_black(rgb: list[int]) -> bool:
    return max(rgb) < 40


def test_a_delivery_reaches_done(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api, server: Server
) -> None:
    """At full speed a delivery is done within seconds, and the page shows it.

    First in this file on purpose: the robot still stands at its start pose.

    The robot is mapless and sometimes gets stuck at a door frame; the planner then
    fails the delivery after its retries (the page shows why). One such failure is
    tolerated with a second delivery, so this test is about the dashboard, not about
    the reliability of the behaviours (measured by ``errand experiment random``).
    """
    member = pages.signed_in(make_user())
    operator = pages.signed_in(make_user("operator"))
    operator.locator("#speed-form").get_by_role("button", name="max").click()
    expect(operator.get_by_label("Speed factor")).to_have_value("0")

    failures = []
    for from_room, to_room in (("room2", "room1"), ("room3", "room4")):
        delivery_id = submit(member, from_room, to_room)
        row = member.locator(f"#mine-list li[data-id='{delivery_id}']")
        expect(row).to_have_attribute(
            "data-status", re.compile("done|failed"), timeout=DONE_TIMEOUT_MS
        )
        if row.get_attribute("data-status") == "done":
            break
        failures.append(row.locator(".mine-meta").inner_text())
    else:
        robots = api.call("GET", "/api/robots", ADMIN).json()
        pytest.fail(f"no delivery reached done: {failures}\nrobots: {robots}\n{server.log_tail()}")
    expect(row.locator(".badge.st-done")).to_be_visible()
    expect(member.locator(f"#queue-list li[data-id='{delivery_id}']")).to_have_count(0)
    if failures:
        print(f"a first delivery failed on the robot's side: {failures}")


def test_member_submits_a_delivery_and_sees_it_in_the_queue(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user())

    delivery_id = submit(page, "room2", "room1", note="the blue folder")

    row = page.locator(f"#queue-list li[data-id='{delivery_id}']")
    expect(row).to_contain_text("room2 (Kitchen) → room1 (Mail room)")
    expect(row).to_contain_text("you")
    mine = page.locator(f"#mine-list li[data-id='{delivery_id}']")
    expect(mine).to_contain_text("the blue folder")
    expect(mine).to_contain_text("position")
    # Opening the row explains its place: the four terms of Eq. 3-4 and the history.
    row.get_by_role("button").first.click()
    why = row.locator(".q-why")
    for term in ("Deadline", "Order", "Location", "Feedback", "Total"):
        expect(why).to_contain_text(term)
    expect(why.locator(".history")).to_contain_text("submitted")


def test_critical_moves_a_delivery_up_the_queue(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user())
    ids = [
        submit(page, a, b) for a, b in (("room2", "room1"), ("room3", "room4"), ("room4", "room2"))
    ]
    last = ids[-1]
    page.wait_for_function(
        "id => +document.querySelector(`#queue-list li[data-id='${id}']`)?.dataset.position >= 2",
        arg=last,
    )
    before = position_of(page, last)

    mine = page.locator(f"#mine-list li[data-id='{last}']")
    mine.get_by_role("button", name="Critical").click()

    expect(mine.get_by_role("button", name="Critical")).to_have_attribute("aria-pressed", "true")
    expect(mine.locator(".badge.fb-critical")).to_be_visible()
    page.wait_for_function(
        """([id, before]) =>
            +document.querySelector(`#queue-list li[data-id='${id}']`).dataset.position < before""",
        arg=[last, before],
        timeout=3_000,
    )
    after = position_of(page, last)
    assert after < before
    expect(mine).to_contain_text(f"position {after}")


def test_the_robot_marker_moves_on_the_map(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user())
    submit(page, "room2", "room1", note="for the member view screenshot")
    submit(page, "room3", "room4")
    page.wait_for_function(
        "() => document.getElementById('map').dataset.robotX !== undefined",
        timeout=ROBOT_TIMEOUT_MS,
    )
    start = robot_xy(page)

    # At real time the Khepera-sized robot covers several centimetres a second.
    page.wait_for_function(
        """([x, y]) => {
            const d = document.getElementById('map').dataset;
            return Math.hypot(+d.robotX - x, +d.robotY - y) > 40;
        }""",
        arg=list(start),
        timeout=ROBOT_TIMEOUT_MS,
    )
    end = robot_xy(page)
    assert math.dist(start, end) > 40
    expect(page.locator("#robot-module")).not_to_have_text("—")
    expect(page.locator("#robot-bars .bar").first).to_be_visible()
    expect(page.locator("#robot-route li").first).to_be_visible()
    page.locator("#queue-list li .q-main").first.click()
    # some trail behind the robot for the picture: wait until it has moved on again
    page.wait_for_function(
        """([x, y]) => {
            const d = document.getElementById('map').dataset;
            return Math.hypot(+d.robotX - x, +d.robotY - y) > 20;
        }""",
        arg=list(end),
        timeout=ROBOT_TIMEOUT_MS,
    )
    screenshot(page, "member-view")


def test_an_operator_closes_room1s_door_and_the_map_shows_it_black(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    member = pages.signed_in(make_user())
    submit(member, "room4", "room2")
    operator = pages.signed_in(make_user("operator"))
    assert not any(is_black(p) for p in door_pixels(member, "room1"))

    # Click the middle of room1's door on the operator's map.
    x, y = operator.evaluate(
        """() => {
            const m = window.errand.map, d = m.doors.get('room1');
            return m.toCanvas((d.a[0] + d.b[0]) / 2, (d.a[1] + d.b[1]) / 2);
        }"""
    )
    operator.locator("#map").click(position={"x": x, "y": y})

    for page in (operator, member):  # the member sees it through the live feed
        page.wait_for_function(
            "() => document.getElementById('map').dataset.doorRoom1 === 'closed'", timeout=1_000
        )
        page.wait_for_function(
            "() => window.errand.map.sampleDoor('room1')"
            ".filter(p => Math.max(...p) < 40).length >= 3",
            timeout=1_000,
        )
    expect(operator.get_by_role("button", name="Open room1")).to_have_attribute(
        "aria-pressed", "true"
    )
    screenshot(operator, "operator-view")

    # The same with the keyboard: the door buttons beside the map.
    button = operator.get_by_role("button", name="Open room1")
    button.focus()
    operator.keyboard.press("Enter")
    member.wait_for_function(
        "() => document.getElementById('map').dataset.doorRoom1 === 'open'", timeout=1_000
    )
    assert not any(is_black(p) for p in door_pixels(member, "room1"))
    expect(member.locator("#log")).to_contain_text("room1 door opened")


def test_another_member_cannot_see_the_first_ones_note(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    secret = "key-under-the-plant-7431"
    alice = pages.signed_in(make_user())
    delivery_id = submit(alice, "room4", "room3", note=secret)
    expect(alice.locator("#mine-list")).to_contain_text(secret)

    bob = pages.signed_in(make_user())
    row = bob.locator(f"#queue-list li[data-id='{delivery_id}']")
    expect(row).to_contain_text("room4 (Print room) → room3 (Meeting room)")
    row.get_by_role("button").first.click()
    expect(row.locator(".history")).to_contain_text("submitted")
    # Feedback from alice reaches bob's page through the live feed, still without the note.
    alice.locator(f"#mine-list li[data-id='{delivery_id}']").get_by_role(
        "button", name="Minor"
    ).click()
    expect(row.locator(".badge.fb-minor")).to_be_visible()

    assert secret not in bob.locator("body").inner_text()
    assert secret not in bob.content()
    assert secret not in bob.evaluate("JSON.stringify([...window.errand.state.history.values()])")


def test_another_members_page_shows_the_robots_route_with_the_rooms_filled_in(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    alice = pages.signed_in(make_user())
    submit(alice, "room3", "room2")
    # bob may not read alice's delivery: his page asks the server what it runs
    bob = pages.signed_in(make_user())
    steps = bob.locator("#robot-route li")
    expect(steps).to_have_count(6, timeout=ROBOT_TIMEOUT_MS)
    assert [re.sub(r"^\d+", "", t).strip() for t in steps.all_inner_texts()] == [
        "navigate",
        "go to room room3",
        "find object",
        "navigate",
        "go to room room2",
        "release object",
    ]
    # the map's route places the modules by the server's catalogue (GET /api/modules):
    # the two doors, the parcel, the drop-off; leaving a room has no place of its own
    labels = """() => {
        const route = [...window.errand.map.routes.values()][0] ?? [];
        return route.filter((p) => p.label).map((p) => p.label).join(" ");
    }"""
    bob.wait_for_function(f"({labels})().length > 0", timeout=ROBOT_TIMEOUT_MS)
    assert bob.evaluate(labels) == "go_to_room find_object go_to_room release_object"


def test_a_command_without_a_library_entry_asks_its_owner_for_a_sequence(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user())
    form = page.locator("#submit-form")
    form.locator("summary", has_text="Command").click()
    form.get_by_label("Command", exact=True).fill("fetch_mail")
    delivery_id = submit(page, "room1", "room2")

    notice = page.locator(f"#notices .notice[data-id='{delivery_id}']")
    expect(notice).to_contain_text("needs input")
    notice.get_by_role("button", name="Give sequence").click()
    dialog = page.locator("#sequence-dialog")
    expect(dialog).to_be_visible()
    definition = dialog.get_by_label("Definition")
    expect(definition).to_have_value(re.compile("subtasks"))

    definition.fill('{"subtasks": [')  # broken JSON is caught before it is sent
    dialog.get_by_role("button", name="Send sequence").click()
    expect(dialog.locator("[data-error-for=definition]")).to_contain_text("not valid JSON")

    definition.fill(
        '{"subtasks": [{"name": "go", "modules": ['
        '{"module": "navigate", "params": {}},'
        '{"module": "go_to_room", "params": {"room": "$to"}}]}]}'
    )
    dialog.get_by_role("button", name="Send sequence").click()
    expect(dialog).to_be_hidden()
    expect(page.locator(f"#mine-list li[data-id='{delivery_id}']")).not_to_have_attribute(
        "data-status", "needs_input"
    )
    expect(notice).to_have_count(0)


def test_an_operator_edits_the_library_and_sees_why_a_definition_is_refused(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    pages.allow("status of 422")  # the refused definition below is meant to be refused
    page = pages.signed_in(make_user("operator"))
    library = page.locator("#library-form")
    library.get_by_label("Command").select_option("go")
    definition = library.get_by_label("Definition (JSON)")
    original = definition.input_value()

    definition.fill(original.replace('"navigate"', '"fly"', 1))
    library.get_by_role("button", name="Save new version").click()
    expect(library.locator("[data-error-for=definition]")).to_contain_text("unknown module 'fly'")
    expect(definition).to_have_attribute("aria-invalid", "true")

    definition.fill(original)
    library.get_by_label("Reason").fill("same sequence, checked from the dashboard")
    library.get_by_role("button", name="Save new version").click()
    expect(library.locator("#library-ok")).to_contain_text("Saved go version")

    users = page.locator("#user-form")
    users.get_by_label("User name").fill(f"carol{time.monotonic_ns() % 100000}")
    users.get_by_label("Password").fill("carol-password")
    users.get_by_role("button", name="Add user").click()
    expect(users.locator("#user-ok")).to_contain_text("(member)")


def test_the_dashboard_fits_a_phone(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    page = pages.signed_in(make_user(), viewport=PHONE)
    submit(page, "room1", "room3", note="phone test")
    width = page.evaluate("document.documentElement.scrollWidth")
    assert width <= PHONE["width"], f"the page scrolls sideways: {width} px"
    box = page.locator("#map").bounding_box()
    assert box is not None and box["width"] <= PHONE["width"]
    screenshot(page, "phone-view")


def test_a_queue_of_200_arrives_live_and_a_refresh_keeps_its_rows(
    pages: Pages, make_user: Callable[..., tuple[str, str]]
) -> None:
    """Timing is bench/dashboard.py's; here: what a keyed refresh keeps and touches."""
    page = pages.signed_in(make_user())
    # 200 submissions at once, straight to the API with the page's own token.
    page.evaluate(
        """async () => {
            const token = sessionStorage.getItem('errand.token');
            await Promise.all([...Array(200).keys()].map(i => fetch('/api/deliveries', {
                method: 'POST',
                headers: {'Content-Type': 'application/json', Authorization: `Bearer ${token}`},
                body: JSON.stringify({from_room: `room${i % 4 + 1}`,
                                      to_room: `room${(i + 1) % 4 + 1}`, due_in_s: 600 + i}),
            })));
        }"""
    )
    # They arrive through the live feed: no reload, no polling.
    expect(page.locator("#queue-list li")).to_have_count(200, timeout=10_000)
    outcome = page.evaluate(
        """() => {
            const list = document.querySelector('#queue-list');
            const before = [...list.children];
            const base = window.errand.state.queue;
            const observer = new MutationObserver(() => {});
            observer.observe(list, {subtree: true, childList: true, attributes: true,
                                    characterData: true});
            window.errand.queue.setItems(base);  // nothing changed
            const untouched = observer.takeRecords().length;
            window.errand.queue.setItems(base.map(q => ({...q, position: q.position + 1})));
            const touched = observer.takeRecords().length;
            observer.disconnect();
            const after = [...list.children];
            const shown = after.map(el => Number(el.dataset.position));
            window.errand.queue.setItems(base);
            return {
                untouched, touched, shown,
                same_nodes: after.length === before.length
                    && after.every((el, i) => el === before[i]),
                wanted: base.map(q => q.position + 1),
            };
        }"""
    )
    assert outcome["untouched"] == 0  # an unchanged queue changes nothing in the page
    assert outcome["touched"] > 0
    assert outcome["same_nodes"]  # every row updated in place: open panels and focus survive
    assert outcome["shown"] == outcome["wanted"]


def test_a_page_whose_token_is_signed_out_elsewhere_signs_out(
    pages: Pages, make_user: Callable[..., tuple[str, str]], api: Api
) -> None:
    """The live feed ends with its token; the page notices and shows the sign-in form."""
    page = pages.signed_in(make_user())
    token = page.evaluate("() => sessionStorage.getItem('errand.token')")
    # the feed's URL carries a single-use ticket, never the token
    assert token and token not in page.evaluate(
        "() => performance.getEntriesByType('resource').map(e => e.name).join(' ')"
    )
    pages.allow("401")  # the refused ticket request after the sign-out
    answer = api.client.post("/api/auth/logout", headers={"Authorization": f"Bearer {token}"})
    assert answer.status_code == 204
    expect(page.locator("#signin-view")).to_be_visible(timeout=10_000)
    assert page.evaluate("() => sessionStorage.getItem('errand.token')") is None


def test_the_api_docs_work_under_the_content_security_policy(pages: Pages) -> None:
    """Swagger UI from the bundled files, started by our script: it lists the routes and
    logs no policy violation (a console error would fail the test)."""
    page = pages.open()
    page.goto("/docs")
    expect(page.locator(".opblock-summary-path", has_text="/api/deliveries").first).to_be_visible(
        timeout=20_000
    )
    assert page.locator(".opblock").count() > 15
