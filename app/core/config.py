"""Service configuration, read from the environment (prefix ``ERRAND_``).

Every tunable of the service lives here: where the database is, where to listen,
how fast the simulation runs, the planner's weights.  Nothing else in the code
reads environment variables.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path

from pydantic import AliasChoices, Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.core.security import webhook_key


def _checkout_var_dir() -> Path:
    """``var/`` of the checkout this code runs from, wherever the command is started;
    ``./var`` when the package is installed elsewhere (e.g. into an image)."""
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").is_file() and (root / "migrations").is_dir():
        return root / "var"
    return Path("var")


DEFAULT_VAR_DIR = _checkout_var_dir()
"""Where the default database and the first operator's password file live."""


def default_database_url(var_dir: Path = DEFAULT_VAR_DIR) -> str:
    """The embedded default: ``errand.db`` in the checkout's ``var/`` (see above)."""
    return f"sqlite+aiosqlite:///{var_dir / 'errand.db'}"


class PlannerMode(StrEnum):
    """How the planner orders the open work (``ERRAND_PLANNER_MODE``)."""

    OPTIMISE = "optimise"  #: by the planner's own travel-cost estimates, with a switch margin
    PAPER = "paper"  #: Eq (5)'s rules as published, so the paper's experiment is reproducible
    OFF = "off"  #: no adjustment: Eq (3)-(4) order only (the experiments' baseline)


class PlannerSettings(BaseSettings):
    """Weights of Eq (3)-(5) and the hold timeout (see docs/PLANNER.md)."""

    model_config = SettingsConfigDict(env_prefix="ERRAND_PLANNER_", extra="ignore")

    alpha: float = Field(1.0, ge=0, description="Eq (3) weight of the deadline term")
    beta: float = Field(0.5, ge=0, description="Eq (3) weight of the submission-order term")
    lam: float = Field(0.3, ge=0, description="Eq (4) bonus when the robot is in From(i)")
    critical_bonus: float = Field(10.0, description="Eq (4) f(Critical): above all normal work")
    minor_penalty: float = Field(
        -2.0, description="Eq (4) f(Minor): below all normal work (P + location <= 1.8)"
    )
    hold_timeout_s: float = Field(
        600.0, gt=0, description="how long Wait holds a task no robot carries"
    )
    wait_active_s: float = Field(
        60.0, gt=0, description="the longest Wait holds a robot that carries the task's parcel"
    )
    wait_max_s: float = Field(
        900.0, gt=0, description="repeated Wait never holds a task longer after the first"
    )
    slack_threshold_s: float = Field(60.0, ge=0, description="Eq (5) slack needed to switch")
    gripper_capacity: int = Field(1, ge=1, description="objects a robot can hold at once")
    max_queue: int = Field(10_000, ge=1, description="open tasks the queue accepts")
    max_open_per_user: int = Field(
        50,
        ge=1,
        # read as ERRAND_MAX_OPEN_PER_USER (SPEC §6): a limit on users, not a planner weight
        validation_alias=AliasChoices("max_open_per_user", "ERRAND_MAX_OPEN_PER_USER"),
        description="open deliveries a member may have at once (operators exempt)",
    )
    mode: PlannerMode = Field(
        PlannerMode.OPTIMISE, description="optimise | paper (Eq 5 as published) | off (baseline)"
    )
    switch_margin_steps: float = Field(
        60.0, ge=0, description="optimise: the estimated gain an order must have over going on"
    )
    step_s: float = Field(0.064, gt=0, description="seconds per control step (estimates)")
    lease_s: float = Field(30.0, gt=0, description="how long a robot's claim lasts unrenewed")
    max_attempts: int = Field(3, ge=1, description="stuck reports before a task fails")
    max_deadline_horizon_s: float = Field(
        30 * 24 * 3600.0, gt=0, description="how far ahead a deadline may be"
    )

    @property
    def adjustment(self) -> bool:
        """Whether the open work's order is adjusted at all (any mode but ``off``)."""
        return self.mode is not PlannerMode.OFF


class SignInSettings(BaseSettings):
    """Bounds on sign-in work and the failure throttle (see docs/SECURITY.md)."""

    model_config = SettingsConfigDict(env_prefix="ERRAND_SIGN_IN_", extra="ignore")

    hash_concurrency: int = Field(
        2, ge=1, description="password checks running at once (each in a worker thread)"
    )
    max_pending: int = Field(
        32, ge=1, description="sign-ins in progress at once, waiting ones included; more: 429"
    )
    max_pending_per_address: int = Field(
        4, ge=1, description="sign-ins in progress at once from one client address; more: 429"
    )
    wait_s: float = Field(
        2.0, gt=0, description="how long a sign-in waits for a password check slot; then 429"
    )
    free_failures: int = Field(
        5, ge=1, description="failures per (name, address) before delays start"
    )
    free_failures_per_address: int = Field(
        20, ge=1, description="failures per address, over all names, before delays start"
    )
    max_delay_s: float = Field(
        300.0, gt=0, description="longest delay the doubling reaches (seconds)"
    )
    forget_after_s: float = Field(
        900.0, gt=0, description="failures older than this are forgotten (seconds)"
    )


class Settings(BaseSettings):
    """The service's settings; ``Settings()`` reads ``ERRAND_*`` from the environment."""

    model_config = SettingsConfigDict(env_prefix="ERRAND_", extra="ignore")

    database_url: str = Field(
        default_factory=default_database_url,
        description="SQLAlchemy async URL: sqlite+aiosqlite:///… or postgresql+asyncpg://…",
    )
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    sim_speed: float = Field(
        1.0, ge=0, description="simulation speed factor: 1 = real time, 0 = as fast as possible"
    )
    robot_id: str = Field("r1", min_length=1, max_length=32)
    run_worker: bool = Field(True, description="run one robot worker inside `errand serve`")
    world: str = Field("office", description="world name (app/robot/worlds) or a file path")
    seed: int = 1
    world_url: str | None = Field(
        None,
        description="ws://host:port of the `errand world` process: workers drive their robot "
        "there and `errand serve` shows its robots; unset: each process simulates its own office "
        "(`errand world` itself listens on ws://127.0.0.1:8765 when unset)",
    )
    world_token: SecretStr | None = Field(
        None,
        description="shared secret of the `errand world` process: it refuses every connection "
        "that does not send it; workers and `errand serve` send it on connect (required by "
        "`errand world` and with ERRAND_WORLD_URL; never logged)",
    )
    world_tick_deadline_s: float = Field(
        0.25, gt=0, description="`errand world`: longest a tick waits for a robot's command"
    )
    world_checkpoint_every: int = Field(
        250, ge=1, description="`errand world`: ticks between checkpoints to the database"
    )
    token_ttl_s: int = Field(12 * 3600, gt=0, description="bearer token lifetime")
    log_level: str = "INFO"
    admin_password: SecretStr | None = Field(
        None, description="password of the operator created on first start (random if unset)"
    )
    admin_password_file: Path = Field(
        DEFAULT_VAR_DIR / "admin-password",
        description="where a generated first-operator password is written (mode 0600)",
    )
    forwarded_allow_ips: str = Field(
        "",
        description="addresses whose X-Forwarded-For / -Proto are trusted, comma-separated "
        "(a proxy in front of the service); empty: none, the peer address is the client",
    )
    max_streams_per_user: int = Field(
        5, ge=1, description="live-feed connections a user may hold open at once"
    )
    metrics_token: SecretStr | None = Field(
        None,
        description="bearer token that opens GET /metrics to non-loopback clients "
        "(unset: loopback only)",
    )
    stall_notice_s: float = Field(
        30.0, gt=0, description="seconds a robot waits at a closed door before its users are told"
    )
    door_wait_s: float = Field(
        120.0,
        gt=0,
        description="seconds a robot carrying nothing waits at a closed door before it sets "
        "the delivery aside until the door opens",
    )
    webhook_url: str | None = Field(
        None, description="where notices are POSTed, signed as Standard Webhooks describe"
    )
    webhook_secret: SecretStr | None = Field(
        None, description="the webhooks' signing secret, whsec_ followed by base64"
    )
    sign_in: SignInSettings = Field(default_factory=SignInSettings)
    planner: PlannerSettings = Field(default_factory=PlannerSettings)

    @field_validator("database_url")
    @classmethod
    def _known_driver(cls, value: str) -> str:
        if not value.startswith(("sqlite+aiosqlite://", "postgresql+asyncpg://")):
            raise ValueError(
                "must start with sqlite+aiosqlite:// or postgresql+asyncpg:// "
                f"(got {value.split('://', 1)[0]!r})"
            )
        return value

    @field_validator("world_url")
    @classmethod
    def _world_url(cls, value: str | None) -> str | None:
        if value is None or not value.strip():
            return None
        if not value.startswith(("ws://", "wss://")):
            raise ValueError(f"must start with ws:// or wss:// (got {value.split('://', 1)[0]!r})")
        if "@" in value.split("://", 1)[1].split("/", 1)[0]:
            # URLs are logged; the credential goes in ERRAND_WORLD_TOKEN
            raise ValueError("must not carry a user or password: set ERRAND_WORLD_TOKEN instead")
        return value

    @field_validator("world_token")
    @classmethod
    def _world_token(cls, value: SecretStr | None) -> SecretStr | None:
        if value is None or not value.get_secret_value().strip():
            return None
        if len(value.get_secret_value()) < 16:
            raise ValueError("must be at least 16 characters (e.g. `openssl rand -hex 16`)")
        return value

    @model_validator(mode="after")
    def _world_url_needs_a_token(self) -> Settings:
        if self.world_url is not None and self.world_token is None:
            raise ValueError("ERRAND_WORLD_URL needs ERRAND_WORLD_TOKEN, the world's shared secret")
        return self

    @model_validator(mode="after")
    def _webhook_needs_a_secret(self) -> Settings:
        if self.webhook_secret is not None:
            webhook_key(self.webhook_secret.get_secret_value())  # ValueError says why
        if self.webhook_url is not None:
            if self.webhook_secret is None:
                raise ValueError("ERRAND_WEBHOOK_URL needs ERRAND_WEBHOOK_SECRET (whsec_…)")
            if not self.webhook_url.startswith(("http://", "https://")):
                raise ValueError("ERRAND_WEBHOOK_URL must be an http:// or https:// URL")
        return self

    @property
    def is_sqlite(self) -> bool:
        """True for the embedded SQLite database."""
        return self.database_url.startswith("sqlite")
