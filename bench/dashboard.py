"""Benchmark: re-rendering the dashboard's queue of 200 rows, against a fresh render.

Run: ``.venv/bin/python bench/dashboard.py [--rows 200] [--repeat 20]``

Starts ``errand serve`` on 127.0.0.1 (SQLite, a temporary database, robot idle) and the
system Chromium through Playwright, signs a member in, submits ``--rows`` deliveries and
waits until the page shows them (through its live feed).  Then, in the page, it times
``--repeat`` times each:

* the baseline: a fresh render (the list emptied, then every row built from scratch —
  what a page that rebuilds its list on every update would do);
* a keyed refresh with every row changed (all positions moved by one);
* a keyed refresh with nothing changed (the common case: a queue event elsewhere),
  timed over 100 calls at a time (one is below the page clock's resolution).

It prints the median milliseconds and the ratios to the baseline; the last line of
stdout is JSON with the figures.  Every wait is bounded.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import httpx
from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
ADMIN_PASSWORD = "bench-admin-password"
MEMBER = ("bench-member", "bench-member-password")

TIME_IN_PAGE = """([kind, repeat]) => {
    const view = window.errand.queue;
    const list = document.querySelector('#queue-list');
    const base = window.errand.state.queue;
    const times = [];
    for (let i = 0; i < repeat; i++) {
        const moved = base.map(q => ({...q, position: q.position + 1 + i}));
        view.setItems(base);  // start each round from the page's own rows
        const t0 = performance.now();
        if (kind === 'fresh') {
            list.replaceChildren();
            view.rows.rows.clear();  // forget every row: all are built anew
            view.setItems(moved);
        } else if (kind === 'changed') {
            view.setItems(moved);
        } else {
            // far below the page clock's resolution once: time 100 and take the mean
            for (let k = 0; k < 100; k++) view.setItems(base);
        }
        times.push((performance.now() - t0) / (kind === 'unchanged' ? 100 : 1));
    }
    view.setItems(base);
    return times;
}"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="errand-bench-dashboard-"))
    env = {
        **os.environ,
        "ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{folder / 'errand.db'}",
        "ERRAND_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "ERRAND_RUN_WORKER": "false",
        "ERRAND_LOG_LEVEL": "WARNING",
        # one member submits hundreds at once here; the open limit is tested elsewhere
        "ERRAND_MAX_OPEN_PER_USER": "100000",
    }
    errand = [sys.executable, "-m", "app.cli"]
    subprocess.run([*errand, "db", "upgrade"], env=env, cwd=ROOT, check=True, capture_output=True)
    subprocess.run(
        [*errand, "users", "add", MEMBER[0], "--role", "member", "--password", MEMBER[1]],
        env=env,
        cwd=ROOT,
        check=True,
        capture_output=True,
    )
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(64)
        base_url = f"http://127.0.0.1:{listener.getsockname()[1]}"
        server = subprocess.Popen(
            [*errand, "serve", "--fd", str(listener.fileno())],
            env=env,
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(listener.fileno(),),
        )
    try:
        httpx.get(f"{base_url}/healthz", timeout=60).raise_for_status()  # waits in the backlog
        figures = measure(base_url, args.rows, args.repeat)
    finally:
        server.terminate()
        server.wait(timeout=20)
    fresh = figures["fresh_ms"]
    print(f"{args.rows} rows, median of {args.repeat}:")
    print(f"  fresh render (baseline)      {fresh:7.2f} ms")
    for kind in ("changed", "unchanged"):
        ms = figures[f"{kind}_ms"]
        print(f"  keyed refresh, {kind:<9}     {ms:7.3f} ms   ratio {ms / fresh:.3f}")
    result = {
        "bench": "dashboard",
        "rows": args.rows,
        **figures,
        "changed_vs_fresh": round(figures["changed_ms"] / fresh, 3),
        "unchanged_vs_fresh": round(figures["unchanged_ms"] / fresh, 4),
    }
    print(json.dumps(result))


def measure(base_url: str, rows: int, repeat: int) -> dict[str, float]:
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=CHROMIUM, headless=True, args=["--no-sandbox", "--disable-gpu"]
        )
        page = browser.new_page(viewport={"width": 1440, "height": 900})
        page.goto(base_url)
        form = page.locator("#signin-form")
        form.get_by_label("User name").fill(MEMBER[0])
        form.get_by_label("Password").fill(MEMBER[1])
        form.get_by_role("button", name="Sign in").click()
        page.locator("#live-status[data-state=live]").wait_for(timeout=30_000)
        page.evaluate(
            """async (rows) => {
                const token = sessionStorage.getItem('errand.token');
                for (let i = 0; i < rows; i += 50) {
                    await Promise.all([...Array(Math.min(50, rows - i)).keys()].map(j =>
                        fetch('/api/deliveries', {
                            method: 'POST',
                            headers: {'Content-Type': 'application/json',
                                      Authorization: `Bearer ${token}`},
                            body: JSON.stringify({from_room: `room${(i + j) % 4 + 1}`,
                                                  to_room: `room${(i + j + 1) % 4 + 1}`,
                                                  due_in_s: 3600}),
                        })));
                }
            }""",
            rows,
        )
        page.wait_for_function(
            "(n) => document.querySelectorAll('#queue-list li').length === n",
            arg=rows,
            timeout=60_000,
        )
        figures = {
            f"{kind}_ms": round(statistics.median(page.evaluate(TIME_IN_PAGE, [kind, repeat])), 4)
            for kind in ("fresh", "changed", "unchanged")
        }
        browser.close()
    return figures


if __name__ == "__main__":
    main()
