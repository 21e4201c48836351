"""Settings come from ERRAND_* variables and refuse what cannot work."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from app.core.config import Settings

ROOT = Path(__file__).resolve().parents[3]


def test_defaults_are_the_embedded_database_and_loopback(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    for name in ("ERRAND_DATABASE_URL", "ERRAND_HOST", "ERRAND_PORT", "ERRAND_SIM_SPEED"):
        monkeypatch.delenv(name, raising=False)
    # the same file wherever a command is started: the checkout's var/, not the cwd's
    monkeypatch.chdir(tmp_path)
    settings = Settings()
    assert settings.database_url == f"sqlite+aiosqlite:///{ROOT / 'var' / 'errand.db'}"
    assert settings.admin_password_file == ROOT / "var" / "admin-password"
    assert (settings.host, settings.port, settings.sim_speed) == ("127.0.0.1", 8000, 1.0)
    assert settings.is_sqlite


def test_environment_overrides(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ERRAND_DATABASE_URL", "postgresql+asyncpg://u@db:5432/errand")
    monkeypatch.setenv("ERRAND_PORT", "9001")
    monkeypatch.setenv("ERRAND_SIM_SPEED", "0")
    monkeypatch.setenv("ERRAND_PLANNER_ALPHA", "2.5")
    settings = Settings()
    assert settings.port == 9001 and settings.sim_speed == 0.0
    assert not settings.is_sqlite
    assert settings.planner.alpha == 2.5


@pytest.mark.parametrize(
    ("name", "value", "field"),
    [
        ("ERRAND_DATABASE_URL", "mysql://x/y", "database_url"),
        ("ERRAND_SIM_SPEED", "-1", "sim_speed"),
        ("ERRAND_PORT", "70000", "port"),
    ],
)
def test_bad_values_name_the_field(
    monkeypatch: pytest.MonkeyPatch, name: str, value: str, field: str
) -> None:
    monkeypatch.setenv(name, value)
    with pytest.raises(ValidationError) as info:
        Settings()
    assert [e["loc"][0] for e in info.value.errors()] == [field]


def test_a_world_url_needs_the_world_token_and_never_carries_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("ERRAND_WORLD_TOKEN", raising=False)
    assert Settings().world_url is None and Settings().world_token is None  # `make run`
    with pytest.raises(ValidationError, match="needs ERRAND_WORLD_TOKEN"):
        Settings(world_url="ws://127.0.0.1:8765")
    with pytest.raises(ValidationError, match="set ERRAND_WORLD_TOKEN instead"):
        Settings(world_url="ws://r1:a-long-enough-token@127.0.0.1:8765")
    monkeypatch.setenv("ERRAND_WORLD_TOKEN", "a-long-enough-token")
    settings = Settings(world_url="ws://127.0.0.1:8765")
    assert settings.world_token is not None
    assert "a-long-enough-token" not in repr(settings)  # a SecretStr: masked wherever shown
