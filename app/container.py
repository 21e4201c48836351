"""What one process holds while it runs: settings, clock, database and services.

A plain record: :func:`app.bootstrap.build` fills it (the only place that does), the
API reads its services from it, and :func:`app.bootstrap.build_worker` hands its pieces
to the robot workers.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime

from app.accounts.ratelimit import SignInThrottle
from app.accounts.service import AccountService
from app.core.clock import Clock
from app.core.config import Settings
from app.db.engine import Database
from app.db.robot_repository import SqlRobotStore
from app.events import EventHub, QueueFeed
from app.metrics import Metrics
from app.office.service import OfficeService
from app.robot.world import World
from app.scheduler.batcher import SubmitBatcher
from app.scheduler.model import Actor
from app.scheduler.service import QueueService
from app.scheduler.views import DeliveryView, SubmitRequest
from app.webhooks import WebhookSender


@dataclass
class Container:
    """The process's long-lived objects.

    ``queue`` is the queue as users change it: every write it commits wakes the robot
    workers parked in this process and the live feed (the rule lives in its store, see
    :class:`app.bootstrap.WakingStore`).  ``robot_queue`` is the same queue for this
    process's robot workers: their own claims, reports and heartbeats wake nobody.
    ``work_available`` is the event those workers wait on; ``wake_workers`` sets it
    and pokes the feed (for changes learnt from other processes).
    """

    settings: Settings
    clock: Clock
    db: Database
    accounts: AccountService
    world: World
    hub: EventHub
    office: OfficeService
    queue: QueueService
    robot_queue: QueueService
    robots: SqlRobotStore
    feed: QueueFeed
    metrics: Metrics
    batcher: SubmitBatcher
    sign_in_throttle: SignInThrottle
    work_available: asyncio.Event
    wake_workers: Callable[[], None]
    """Something changed: parked workers in this process look again, the feed reads."""
    streams: dict[int, int] = field(default_factory=dict)
    webhooks: WebhookSender | None = None
    """Sends notices to ``ERRAND_WEBHOOK_URL`` when it is set (a task of the API process)."""
    """Live-feed connections open in this process, per user id."""

    @property
    def room_names(self) -> tuple[str, ...]:
        return self.world.rooms

    async def submit_delivery(
        self,
        actor: Actor,
        *,
        command: str,
        from_room: str | None,
        to_room: str,
        deadline: datetime,
        note: str | None,
    ) -> DeliveryView:
        """Submit through the batcher (concurrent submissions share a transaction)."""
        return await self.batcher.submit(
            actor,
            SubmitRequest(
                from_room=from_room, to_room=to_room, deadline=deadline, command=command, note=note
            ),
        )

    async def close(self) -> None:
        await self.db.dispose()
