"""Browser-test fixtures: a real ``errand serve`` process and the system Chromium.

The server runs on 127.0.0.1, on a socket the fixture binds, against a fresh, migrated
SQLite file.
It starts at real-time speed (1) so that a delivery stays in the queue long enough to
be reprioritised while the robot is seen moving; the test that waits for a delivery to
finish switches the speed to "as fast as possible" through the operator's controls.
"""

from __future__ import annotations

import itertools
import os
import shutil
import socket
import subprocess
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, BrowserContext, ConsoleMessage, Page, sync_playwright

ROOT = Path(__file__).resolve().parents[2]
ERRAND = ROOT / ".venv" / "bin" / "errand"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
ADMIN_PASSWORD = "admin-password-for-tests"
SCREENSHOT_DIRS = (ROOT / "docs" / "screenshots", ROOT / "test-artifacts")
LAPTOP = {"width": 1440, "height": 900}
PHONE = {"width": 390, "height": 844}
START_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 10.0


def _errand() -> list[str]:
    # Prefer the project's own entry point; fall back to the running interpreter.
    if ERRAND.exists():
        return [str(ERRAND)]
    found = shutil.which("errand")
    return [found] if found else [sys.executable, "-m", "app.cli"]


@dataclass
class Server:
    """A running ``errand serve``: where it listens and its log file."""

    base_url: str
    log: Path
    process: subprocess.Popen[bytes]

    def log_tail(self, lines: int = 40) -> str:
        text = self.log.read_text(errors="replace") if self.log.exists() else ""
        return "\n".join(text.splitlines()[-lines:])


@contextmanager
def running_server(
    folder: Path, settings: Mapping[str, str], *, unset: tuple[str, ...] = ()
) -> Iterator[Server]:
    """``errand serve`` on a free port with its robot worker, on a fresh migrated SQLite
    file in ``folder``, with ``settings`` (``ERRAND_…``) over the environment and the
    variables ``unset`` removed from it; always stopped afterwards.

    The test binds the listening socket and hands it to the server (``--fd``), so the
    first request simply waits in the socket's backlog until the service is up.
    """
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(64)
    port = int(listener.getsockname()[1])
    env = {
        **os.environ,
        "ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{folder / 'errand.db'}",
        "ERRAND_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "ERRAND_SIM_SPEED": "1",
        **settings,
    }
    for name in unset:
        env.pop(name, None)
    subprocess.run(
        [*_errand(), "db", "upgrade"], env=env, cwd=ROOT, check=True, capture_output=True
    )
    log = folder / "serve.log"
    with listener, log.open("wb") as out:
        process = subprocess.Popen(
            [*_errand(), "serve", "--fd", str(listener.fileno())],
            env=env,
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT,
            pass_fds=(listener.fileno(),),
        )
    # Our copy of the socket is closed: if the server dies, the waiting request fails.
    running = Server(f"http://127.0.0.1:{port}", log, process)
    try:
        _wait_healthy(running)
        yield running
    finally:
        process.terminate()
        try:
            process.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=STOP_TIMEOUT_S)


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """The default office's server, shared by the session's tests."""
    settings = {
        # one member submits hundreds at once here; the open limit is tested elsewhere
        "ERRAND_MAX_OPEN_PER_USER": "100000",
        # a robot held up at a closed door is announced after 3 s here (30 s by default)
        "ERRAND_STALL_NOTICE_S": "3",
    }
    with running_server(tmp_path_factory.mktemp("errand-browser"), settings) as running:
        yield running


def _wait_healthy(server: Server) -> None:
    """One health request, answered once the service is up (it waited in the backlog)."""
    try:
        response = httpx.get(f"{server.base_url}/healthz", timeout=START_TIMEOUT_S)
    except httpx.HTTPError as exc:
        status = server.process.poll()
        why = f"exited with {status}" if status is not None else f"did not answer ({exc!r})"
        pytest.fail(f"errand serve {why}:\n{server.log_tail()}")
    if response.status_code == 200:
        return
    pytest.fail(f"errand serve is not healthy: {response.text}\n{server.log_tail()}")


class Api:
    """A thin HTTP client for setting up what a test needs (users, deliveries)."""

    def __init__(self, base_url: str) -> None:
        # A fresh connection per call: a kept-alive one that sat idle while a test waited
        # on the page can be closed by the server (keep-alive timeout) just as it is reused.
        self.client = httpx.Client(
            base_url=base_url, timeout=30.0, limits=httpx.Limits(max_keepalive_connections=0)
        )
        self._tokens: dict[str, str] = {}

    def token(self, username: str, password: str) -> str:
        if username not in self._tokens:
            answer = self.client.post(
                "/api/auth/token", data={"username": username, "password": password}
            )
            answer.raise_for_status()
            self._tokens[username] = answer.json()["access_token"]
        return self._tokens[username]

    def call(
        self, method: str, path: str, user: tuple[str, str], **kwargs: object
    ) -> httpx.Response:
        headers = {"Authorization": f"Bearer {self.token(*user)}"}
        answer = self.client.request(method, path, headers=headers, **kwargs)  # type: ignore[arg-type]
        answer.raise_for_status()
        return answer

    def close(self) -> None:
        self.client.close()


ADMIN = ("admin", ADMIN_PASSWORD)
_names = itertools.count(1)


@pytest.fixture(scope="session")
def api(server: Server) -> Iterator[Api]:
    client = Api(server.base_url)
    yield client
    client.close()


@pytest.fixture
def make_user(api: Api) -> Callable[..., tuple[str, str]]:
    """Create a user with a unique name; returns (username, password)."""

    def make(role: str = "member", prefix: str | None = None) -> tuple[str, str]:
        name = f"{prefix or role}{next(_names)}"
        password = f"{name}-password"
        api.call(
            "POST", "/api/users", ADMIN, json={"username": name, "password": password, "role": role}
        )
        return name, password

    return make


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(
            executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS
        )
        yield launched
        launched.close()


@dataclass
class Pages:
    """Opens pages on the dashboard and records their console errors.

    The dashboard's Content-Security-Policy forbids eval, so a test waits on page
    functions (``"() => …"``), never on bare expression strings, which Playwright evals.
    """

    browser: Browser
    base_url: str
    errors: list[str] = field(default_factory=list)
    contexts: list[BrowserContext] = field(default_factory=list)
    allowed: list[str] = field(default_factory=list)

    def allow(self, text: str) -> None:
        """Accept console errors containing ``text`` (a test provoking a refusal)."""
        self.allowed.append(text)

    def open(self, viewport: dict[str, int] | None = None) -> Page:
        context = self.browser.new_context(viewport=viewport or LAPTOP, base_url=self.base_url)
        self.contexts.append(context)
        page = context.new_page()
        page.set_default_timeout(10_000)

        def on_console(message: ConsoleMessage) -> None:
            if message.type == "error" and not any(a in message.text for a in self.allowed):
                self.errors.append(f"console: {message.text} ({message.location.get('url')})")

        page.on("console", on_console)
        page.on("pageerror", lambda error: self.errors.append(f"page error: {error}"))
        page.goto("/")
        return page

    def signed_in(self, user: tuple[str, str], viewport: dict[str, int] | None = None) -> Page:
        page = self.open(viewport)
        sign_in(page, *user)
        return page


def sign_in(page: Page, username: str, password: str) -> None:
    form = page.locator("#signin-form")
    form.get_by_label("User name").fill(username)
    form.get_by_label("Password").fill(password)
    form.get_by_role("button", name="Sign in").click()
    page.locator("#whoami-name", has_text=username).wait_for()
    # Live: the event stream is open, so what follows arrives through it.
    page.locator("#live-status[data-state=live]").wait_for()


@contextmanager
def open_pages(browser: Browser, server: Server) -> Iterator[Pages]:
    """Pages on ``server``, closed afterwards; fails if any of them logged a console error."""
    opened = Pages(browser, server.base_url)
    yield opened
    for context in opened.contexts:
        context.close()
    assert opened.errors == [], "\n".join(opened.errors)


@pytest.fixture
def pages(browser: Browser, server: Server) -> Iterator[Pages]:
    """Pages for one test; the test fails if any of them logged a console error."""
    with open_pages(browser, server) as opened:
        yield opened


def screenshot(page: Page, name: str, *, full_page: bool = True) -> None:
    """Save a PNG of the page to docs/screenshots/ and test-artifacts/."""
    for folder in SCREENSHOT_DIRS:
        folder.mkdir(parents=True, exist_ok=True)
    first = SCREENSHOT_DIRS[0] / f"{name}.png"
    page.screenshot(path=str(first), full_page=full_page)
    for folder in SCREENSHOT_DIRS[1:]:
        shutil.copyfile(first, folder / first.name)
