"""The live feed: one in-process hub that fans events out to every stream subscriber.

Sources publish ``LiveEvent``s (the queue feed tails the database's delivery events;
the robot worker publishes telemetry; the world publishes door changes).  Each
subscriber has a bounded queue: a slow client loses its oldest *telemetry* first and
never blocks a publisher.  Queue events carry the id of their ``delivery_events`` row,
which is also the SSE event id, so a reconnecting client can ask for what it missed.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from app.scheduler.notices import NOTICE_EVENTS, DeliveryBrief, Notice, notice_for

QUEUE = "queue"
"""A delivery changed (submitted, reprioritised, claimed, checkpointed, finished…)."""
ROBOT = "robot"
"""Robot telemetry: pose, rooms, module, behaviour, activations (throttled)."""
WORLD = "world"
"""A door opened or closed, or the simulation speed changed."""
NOTICE = "notice"
"""A message for one user (e.g. a delivery needs their input)."""


@dataclass(frozen=True, slots=True)
class LiveEvent:
    """One event on the live feed.

    ``id`` is set for queue events (the ``delivery_events`` row id) and None otherwise.
    ``user_id`` restricts the event to one user (notices); None means everyone.
    ``operators`` lets every operator have it too (a delivery's notices).
    """

    kind: str
    data: dict[str, Any]
    id: int | None = None
    user_id: int | None = None
    operators: bool = False

    def for_user(self, user_id: int, is_operator: bool) -> bool:
        """Whether this user's streams receive the event."""
        return self.user_id is None or self.user_id == user_id or (self.operators and is_operator)


@dataclass(eq=False)  # identity, not value: subscriptions live in a set
class Subscription:
    """One subscriber's bounded queue; see :meth:`EventHub.subscribe`."""

    accepts: Callable[[LiveEvent], bool]
    queue: asyncio.Queue[LiveEvent] = field(default_factory=lambda: asyncio.Queue(maxsize=256))

    def offer(self, event: LiveEvent) -> None:
        if not self.accepts(event):
            return
        while True:
            try:
                self.queue.put_nowait(event)
                return
            except asyncio.QueueFull:
                self._drop_one()

    def _drop_one(self) -> None:
        # Keep queue events (the client needs them to stay consistent); drop the oldest
        # telemetry first, and only when there is none, the oldest event of any kind.
        items: list[LiveEvent] = []
        while not self.queue.empty():
            items.append(self.queue.get_nowait())
        for i, item in enumerate(items):
            if item.kind == ROBOT:
                del items[i]
                break
        else:
            items.pop(0)
        for item in items:
            self.queue.put_nowait(item)


class EventHub:
    """Fan-out of live events to subscribers in this process."""

    def __init__(self) -> None:
        self._subscriptions: set[Subscription] = set()
        self.last_robot: dict[str, dict[str, Any]] = {}

    def publish(self, event: LiveEvent) -> None:
        """Deliver ``event`` to every subscriber that accepts it (never blocks)."""
        if event.kind == ROBOT:
            self.last_robot[str(event.data.get("robot_id"))] = event.data
        for subscription in list(self._subscriptions):
            subscription.offer(event)

    @contextlib.asynccontextmanager
    async def subscribe(
        self, accepts: Callable[[LiveEvent], bool] = lambda _e: True
    ) -> AsyncIterator[Subscription]:
        """A subscription for the duration of the ``async with`` block."""
        subscription = Subscription(accepts)
        self._subscriptions.add(subscription)
        try:
            yield subscription
        finally:
            self._subscriptions.discard(subscription)


class QueueFeed:
    """Tails the database's delivery events onto the hub (one reader per process).

    The database is the truth; a wake-up (:meth:`poke`, called after local writes, or a
    PostgreSQL NOTIFY from another process) makes it read at once, and it also reads
    every ``poll_s`` seconds so that nothing depends on a wake-up arriving.

    ``briefs(ids)`` gives the deliveries' :class:`~app.scheduler.notices.DeliveryBrief`;
    each :class:`~app.scheduler.notices.Notice` an event gives goes to its owner and the
    operators on the hub, and to ``on_notice`` (awaited; e.g. the webhook outbox).
    """

    def __init__(
        self,
        hub: EventHub,
        events_since: Callable[[int], Any],
        briefs: Callable[[set[int]], Awaitable[Mapping[int, DeliveryBrief]]],
        *,
        poll_s: float = 1.0,
        on_notice: Callable[[Notice], Awaitable[object]] | None = None,
    ) -> None:
        self._hub = hub
        self._events_since = events_since
        self._briefs = briefs
        self._on_notice = on_notice
        self._poll_s = poll_s
        self._wake = asyncio.Event()
        self.cursor = 0

    def poke(self) -> None:
        """Something was written: read soon."""
        self._wake.set()

    async def start_at_latest(self, latest_id: int) -> None:
        """Begin after ``latest_id`` (history is replayed per client, not at start-up)."""
        self.cursor = latest_id

    async def run(self, stop: asyncio.Event) -> None:
        """Read and publish until ``stop`` is set; a failing read is retried next round."""
        while not stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), timeout=self._poll_s)
            self._wake.clear()
            try:
                await self.read_once()
            except Exception:  # the database may be briefly away; try again next round
                await asyncio.sleep(self._poll_s)

    async def read_once(self) -> int:
        """Publish every event after the cursor; returns how many."""
        records = await self._events_since(self.cursor)
        if not records:
            return 0
        needing = {
            r.delivery_id
            for r in records
            if r.delivery_id and (r.kind == "needs_input" or r.kind in NOTICE_EVENTS)
        }
        briefs = await self._briefs(needing) if needing else {}
        owners = {i: b.order.user_id for i, b in briefs.items()}
        for record in records:
            self._hub.publish(queue_event(record))
            brief = briefs.get(record.delivery_id) if record.delivery_id else None
            notice = notice_for(record, brief) if brief is not None else None
            if notice is not None:
                self._hub.publish(
                    LiveEvent(NOTICE, notice.to_json(), user_id=notice.user_id, operators=True)
                )
                if self._on_notice is not None:
                    await self._on_notice(notice)
            if record.kind == "needs_input" and record.delivery_id in owners:
                self._hub.publish(
                    LiveEvent(
                        NOTICE,
                        {
                            "type": "needs_input",
                            "delivery_id": record.delivery_id,
                            "message": "this delivery needs a module sequence from you",
                        },
                        user_id=owners[record.delivery_id],
                    )
                )
            self.cursor = max(self.cursor, record.id)
        return len(records)


def queue_event(record: Any) -> LiveEvent:
    """A stored delivery event as a public live event (notes are never included)."""
    data = {k: v for k, v in dict(record.data).items() if k != "note"}
    return LiveEvent(
        QUEUE,
        {
            "delivery_id": record.delivery_id,
            "kind": record.kind,
            "at": record.at.isoformat(),
            "robot_id": record.robot_id,
            "data": data,
        },
        id=record.id,
    )
