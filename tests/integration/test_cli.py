"""The ``errand`` command answers user mistakes with one clear line, not a traceback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

ERRAND = [sys.executable, "-m", "app.cli"]


def run(args: list[str], env: dict[str, str], stdin: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*ERRAND, *args],
        env={**os.environ, **env},
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.mark.parametrize(
    ("url", "code", "needle"),
    [
        ("mysql://x/y", 2, "ERRAND_DATABASE_URL"),
        ("postgresql+asyncpg://nobody@127.0.0.1:1/x", 3, "cannot use the database"),
    ],
)
def test_serve_with_a_bad_database_fails_in_one_line(url: str, code: int, needle: str) -> None:
    result = run(["serve", "--port", "0"], {"ERRAND_DATABASE_URL": url})
    assert result.returncode == code
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def test_serve_on_an_unmigrated_database_says_how_to_fix_it(tmp_path: Path) -> None:
    url = f"sqlite+aiosqlite:///{tmp_path / 'fresh.db'}"
    result = run(["serve", "--port", "0"], {"ERRAND_DATABASE_URL": url})
    assert result.returncode == 3
    assert "errand db upgrade" in result.stderr and "Traceback" not in result.stderr


def test_db_upgrade_then_users_add(tmp_path: Path) -> None:
    env = {"ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{tmp_path / 'var' / 'e.db'}"}
    assert run(["db", "upgrade"], env).returncode == 0
    added = run(["users", "add", "ada", "--role", "member", "--password", "s3cret-pass"], env)
    assert added.returncode == 0 and "created member 'ada'" in added.stdout
    prompted = run(["users", "add", "bob", "--role", "operator"], env, stdin="another-pass\n")
    assert prompted.returncode == 0 and "created operator 'bob'" in prompted.stdout
    again = run(["users", "add", "ada", "--password", "s3cret-pass"], env)
    assert again.returncode == 1
    assert again.stderr.strip() == "errand: username: 'ada' is already taken"
    # the same rules as the API: length, strength, names unique in any case, known rooms
    short = run(["users", "add", "cy", "--password", "short"], env)
    assert short.returncode == 1 and "password: at least 10 characters" in short.stderr
    common = run(["users", "add", "cy", "--password", "password123"], env)
    assert common.returncode == 1 and "password: too easy to guess" in common.stderr
    upper = run(["users", "add", "ADA", "--password", "s3cret-pass"], env)
    assert upper.returncode == 1 and "already taken" in upper.stderr
    room = run(["users", "add", "cy", "--password", "s3cret-pass", "--home-room", "narnia"], env)
    assert room.returncode == 1 and "home_room: unknown room 'narnia'" in room.stderr
    assert all("Traceback" not in r.stderr for r in (short, common, upper, room))


def test_users_list_passwd_disable_enable(tmp_path: Path) -> None:
    env = {"ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{tmp_path / 'e.db'}"}
    assert run(["db", "upgrade"], env).returncode == 0
    for name, role in (("ada", "operator"), ("bo", "member")):
        added = run(["users", "add", name, "--role", role, "--password", "s3cret-pass"], env)
        assert added.returncode == 0, added.stderr

    def states() -> dict[str, tuple[str, str]]:
        listed = run(["users", "list"], env)
        assert listed.returncode == 0, listed.stderr
        rows = [line.split() for line in listed.stdout.strip().splitlines()[1:]]
        return {r[0]: (r[1], r[2]) for r in rows}

    assert states() == {"ada": ("operator", "active"), "bo": ("member", "active")}
    disabled = run(["users", "disable", "BO"], env)
    assert disabled.returncode == 0 and disabled.stdout.strip() == "bo: disabled"
    assert states()["bo"] == ("member", "disabled")
    enabled = run(["users", "enable", "bo"], env)
    assert enabled.returncode == 0 and states()["bo"] == ("member", "active")
    # the password rules of the API; a prompt reads stdin when it is not a terminal
    weak = run(["users", "passwd", "bo"], env, stdin="password123\n")
    assert weak.returncode == 1 and "password: too easy to guess" in weak.stderr
    reset = run(["users", "passwd", "bo"], env, stdin="another-pass\n")
    assert reset.returncode == 0 and reset.stdout.strip() == "bo: password reset"
    unknown = run(["users", "disable", "nobody"], env)
    assert (
        unknown.returncode == 4 and unknown.stderr.strip() == "errand: username: no user 'nobody'"
    )
    last = run(["users", "disable", "ada"], env)
    assert last.returncode == 1 and "last active operator" in last.stderr
    assert all("Traceback" not in r.stderr for r in (weak, unknown, last))


def test_serve_on_an_inherited_socket_answers_a_request_made_before_it_was_up(
    tmp_path: Path,
) -> None:
    env = {
        "ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{tmp_path / 'e.db'}",
        "ERRAND_ADMIN_PASSWORD": "fd-admin-password",
        "ERRAND_RUN_WORKER": "false",
    }
    assert run(["db", "upgrade"], env).returncode == 0
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(8)
        port = listener.getsockname()[1]
        server = subprocess.Popen(
            [*ERRAND, "serve", "--fd", str(listener.fileno())],
            env={**os.environ, **env},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            pass_fds=(listener.fileno(),),
        )
    try:
        # Sent at once: it waits in the socket's backlog until the service is up.
        response = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=30)
        assert response.status_code == 200 and response.json()["status"] == "ok"
    finally:
        server.terminate()
        out, _ = server.communicate(timeout=20)
    assert f"http://127.0.0.1:{port}/" in out.decode()  # the start line names the real address


def test_world_with_a_bad_url_or_a_taken_port_fails_in_one_line(tmp_path: Path) -> None:
    token = "cli-test-world-token"
    env = {
        "ERRAND_DATABASE_URL": f"sqlite+aiosqlite:///{tmp_path / 'w.db'}",
        "ERRAND_WORLD_TOKEN": token,
    }
    bad = run(["world"], {**env, "ERRAND_WORLD_URL": "http://127.0.0.1:1"})
    assert bad.returncode == 2 and "ERRAND_WORLD_URL" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr
    # the credential is a setting of its own, never part of the (logged) URL
    in_url = run(["world"], {**env, "ERRAND_WORLD_URL": f"ws://r1:{token}@127.0.0.1:1"})
    assert in_url.returncode == 2 and "ERRAND_WORLD_TOKEN instead" in in_url.stderr
    assert token not in in_url.stderr
    # a world without a token would open the office to anyone who can reach its port
    no_token = {k: v for k, v in env.items() if k != "ERRAND_WORLD_TOKEN"}
    bare = run(["world"], no_token)
    assert bare.returncode == 2 and "set ERRAND_WORLD_TOKEN" in bare.stderr
    short = run(["world"], {**env, "ERRAND_WORLD_TOKEN": "short"})
    assert short.returncode == 2 and "at least 16 characters" in short.stderr
    assert "'short'" not in short.stderr  # the value itself is never echoed
    assert run(["db", "upgrade"], env).returncode == 0
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        busy = run(["world"], {**env, "ERRAND_WORLD_URL": f"ws://127.0.0.1:{port}"})
    assert busy.returncode == 3, busy.stderr
    assert busy.stderr.strip().splitlines()[-1].startswith("errand: world: cannot listen")
    assert "Traceback" not in busy.stderr
