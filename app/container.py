"""What one process holds while it runs: settings, clock, database and services.

Built only by the composition root (``app.main`` for the service, ``app.cli`` for the
command line); everything else receives the pieces it needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from app.accounts.ratelimit import SignInLimiter
from app.accounts.service import AccountService
from app.core.clock import Clock, WallClock
from app.core.config import Settings
from app.db.engine import Database


@dataclass
class Container:
    """The process's long-lived objects."""

    settings: Settings
    clock: Clock
    db: Database
    accounts: AccountService
    room_names: tuple[str, ...]
    sign_in_limiter: SignInLimiter = field(default_factory=SignInLimiter)

    @classmethod
    def build(cls, settings: Settings, clock: Clock | None = None) -> Container:
        clock = clock or WallClock()
        db = Database.connect(settings.database_url)
        return cls(
            settings=settings,
            clock=clock,
            db=db,
            accounts=AccountService(db, clock, settings.token_ttl_s),
            room_names=("room1", "room2", "room3", "room4"),
        )

    async def close(self) -> None:
        await self.db.dispose()
