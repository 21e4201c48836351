"""What one process holds while it runs: settings, clock, database and services.

Built only by the composition root (``app.main`` for the service, ``app.cli`` for the
command line); everything else receives the pieces it needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from app.accounts.ratelimit import SignInLimiter
from app.accounts.service import AccountService
from app.core.clock import Clock, WallClock
from app.core.config import Settings
from app.db.engine import Database
from app.events import EventHub
from app.office.service import OfficeService
from app.robot.world import World, load_world


def load_world_setting(value: str) -> World:
    """``ERRAND_WORLD`` is a world name (``office``) or a path to a world file."""
    if value.endswith(".json") or "/" in value:
        return load_world(Path(value))
    return load_world(name=value)


@dataclass
class Container:
    """The process's long-lived objects."""

    settings: Settings
    clock: Clock
    db: Database
    accounts: AccountService
    world: World
    hub: EventHub
    office: OfficeService
    sign_in_limiter: SignInLimiter = field(default_factory=SignInLimiter)

    @classmethod
    def build(cls, settings: Settings, clock: Clock | None = None) -> Container:
        clock = clock or WallClock()
        db = Database.connect(settings.database_url)
        world = load_world_setting(settings.world)
        hub = EventHub()
        return cls(
            settings=settings,
            clock=clock,
            db=db,
            accounts=AccountService(db, clock, settings.token_ttl_s),
            world=world,
            hub=hub,
            office=OfficeService(db, clock, world, hub, settings.sim_speed),
        )

    @property
    def room_names(self) -> tuple[str, ...]:
        return self.world.rooms

    async def on_door_changed(self, room: str, open_: bool) -> None:
        """A door changed: a check event for the planner (SPEC §3, Eq 5)."""

    async def close(self) -> None:
        await self.db.dispose()
