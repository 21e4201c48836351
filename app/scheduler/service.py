"""The queue service: the planner's maths applied to the persistent queue.

Every public method is one unit of work on the :class:`~app.scheduler.ports.QueueStore`:
it reads, decides with the pure functions (Eq 3-5, the library), writes the changed
deliveries and appends their events, and commits — or raises a
:class:`~app.scheduler.errors.DomainError` having written nothing.  Time comes from the
injected :class:`~app.core.clock.Clock` (a ``ManualClock`` advanced 64 ms per step in
simulations, the wall clock in the service).

Callers:

* the API — :meth:`QueueService.submit`, :meth:`get`, :meth:`list_deliveries`,
  :meth:`feedback`, :meth:`cancel`, :meth:`supply_sequence`, :meth:`queue`,
  :meth:`library`, :meth:`put_library`, :meth:`events_since`;
* robot workers — :meth:`claim`, :meth:`report`, :meth:`heartbeat`, :meth:`fail`,
  :meth:`release`.  A robot holds at most one *current* task (the one whose module it
  runs) and possibly tasks it *suspended* by an Eq (5) switch; each task is held by at
  most one robot.  Every report quotes the current task's ``lease_token``; a report
  from a robot whose lease expired or was superseded raises :class:`LeaseLost` and
  changes nothing (fencing).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, replace
from datetime import datetime, timedelta
from typing import Any

import numpy as np

from app.core.clock import Clock
from app.core.config import PlannerSettings
from app.core.limits import MAX_NOTE_LENGTH
from app.scheduler import library as lib
from app.scheduler.adjustment import (
    Candidate,
    HeldTask,
    SwitchDecision,
    decide_next,
    decide_switch,
    pick_resume,
    robot_load,
)
from app.scheduler.errors import (
    DomainError,
    InvalidTransition,
    LeaseLost,
    NotFound,
    PermissionDenied,
    QueueFull,
    QuotaExceeded,
    ReportMismatch,
    ValidationFailed,
)
from app.scheduler.estimates import TravelCosts, cost_key
from app.scheduler.history import HistoryFilter
from app.scheduler.model import (
    Actor,
    Delivery,
    DeliveryStatus,
    EventKind,
    EventRecord,
    FeedbackKind,
    LibraryEntry,
    NewEvent,
    Plan,
    QueueEntry,
)
from app.scheduler.ports import QueueStore, QueueUnit
from app.scheduler.priority import (
    ComponentArrays,
    DispatchClass,
    IntArray,
    PriorityComponents,
    PriorityWeights,
    QueueArrays,
    dispatch_order_arrays,
    priority_arrays,
)
from app.scheduler.views import (
    RETRY,
    Assignment,
    CheckEvent,
    DeliveryView,
    Directive,
    DoorChanged,
    LeaseStatus,
    ModuleState,
    ModuleStuck,
    ModuleSucceeded,
    ModuleView,
    QueueItem,
    RoomRecognised,
    SubmitRequest,
    SubtaskView,
)

DEFAULT_ROOMS: tuple[str, ...] = ("room1", "room2", "room3", "room4", "corridor")
"""The default office's places (the world file is the authority; pass its rooms)."""


def weights_from(settings: PlannerSettings) -> PriorityWeights:
    """The Eq (3)-(4) weights of the configured planner."""
    return PriorityWeights(
        alpha=settings.alpha,
        beta=settings.beta,
        lam=settings.lam,
        critical_bonus=settings.critical_bonus,
        minor_penalty=settings.minor_penalty,
    )


def entry_of(d: Delivery) -> QueueEntry:
    """The ordering fields of a delivery."""
    return QueueEntry(
        id=d.id,
        user_id=d.user_id,
        command=d.command,
        from_room=d.from_room,
        to_room=d.to_room,
        deadline=d.deadline,
        status=d.status,
        feedback=d.feedback,
        hold_until=d.hold_until,
        robot_id=d.robot_id,
        lease_expires_at=d.lease_expires_at,
        checkpoint=d.checkpoint,
        late=d.late,
    )


def _rank(
    entries: list[QueueEntry],
    now: datetime,
    robot_rooms: Collection[str],
    weights: PriorityWeights,
) -> tuple[ComponentArrays, IntArray]:
    """Eq (3)-(4) for ``entries`` and their indices in dispatch order."""
    arrays = QueueArrays.from_entries(entries)
    comps = priority_arrays(arrays, now, robot_rooms, weights)
    return comps, dispatch_order_arrays(arrays, comps)


@dataclass(frozen=True, slots=True)
class Ranking:
    """The open queue ordered at one instant, for one set of robot rooms."""

    entries: list[QueueEntry]
    order: list[int]
    """Indices into ``entries`` in dispatch order."""
    components: list[PriorityComponents]
    classes: list[DispatchClass]

    @staticmethod
    def compute(
        entries: list[QueueEntry],
        now: datetime,
        robot_rooms: Collection[str],
        weights: PriorityWeights,
    ) -> Ranking:
        """Rank ``entries`` (all open tasks) with the vectorised Eq (3)-(4)."""
        comps, order = _rank(entries, now, robot_rooms, weights)
        return Ranking(
            entries=entries,
            order=[int(i) for i in order],
            components=[comps.at(i) for i in range(len(entries))],
            classes=[DispatchClass(int(c)) for c in comps.dispatch_class],
        )

    @staticmethod
    def positions_of(
        entries: list[QueueEntry],
        wanted: Collection[int],
        now: datetime,
        robot_rooms: Collection[str],
        weights: PriorityWeights,
    ) -> dict[int, tuple[int, PriorityComponents, DispatchClass]]:
        """``compute(...).positions()`` restricted to the ids in ``wanted``.

        The whole queue is ranked (vectorised); only the wanted tasks are turned into
        values, so answering a batch of submissions costs little per open task.
        """
        comps, order = _rank(entries, now, robot_rooms, weights)
        position = np.empty(len(entries), dtype=np.int64)
        position[order] = np.arange(1, len(entries) + 1)
        return {
            e.id: (int(position[i]), comps.at(i), DispatchClass(int(comps.dispatch_class[i])))
            for i, e in enumerate(entries)
            if e.id in wanted
        }

    def positions(self) -> dict[int, tuple[int, PriorityComponents, DispatchClass]]:
        """Delivery id → (1-based position, components, class)."""
        return {
            self.entries[i].id: (pos, self.components[i], self.classes[i])
            for pos, i in enumerate(self.order, start=1)
        }

    def ready(self) -> list[int]:
        """Ids of the claimable tasks, best first."""
        return [self.entries[i].id for i in self.order if self.classes[i] is DispatchClass.READY]


class QueueService:
    """Submit, steer and dispatch deliveries; see the module docstring for who calls what.

    ``rooms`` are the world's places (valid ``from_room``/``to_room`` and library rooms).
    """

    def __init__(
        self,
        store: QueueStore,
        clock: Clock,
        settings: PlannerSettings | None = None,
        rooms: Collection[str] = DEFAULT_ROOMS,
    ) -> None:
        self.store = store
        self.clock = clock
        self.settings = settings or PlannerSettings()
        self.rooms = frozenset(rooms)
        self.weights = weights_from(self.settings)

    # -----------------------------------------------------------------------------------
    # Users' side

    async def submit(
        self,
        actor: Actor,
        *,
        from_room: str | None,
        to_room: str,
        deadline: datetime,
        command: str = "deliver",
        note: str | None = None,
    ) -> DeliveryView:
        """Queue a delivery for ``actor`` and return it with its priority and position.

        Raises :class:`ValidationFailed` (unknown room — the message lists the valid
        ones —, ``from_room == to_room``, a deadline not in the future or beyond the
        horizon, a malformed command, a note over ``MAX_NOTE_LENGTH`` characters, a
        departure room the command needs) or :class:`QueueFull`.  A command without a
        library entry is stored as ``needs_input`` with an event asking its user for the
        sequence.
        """
        request = SubmitRequest(
            from_room=from_room, to_room=to_room, deadline=deadline, command=command, note=note
        )
        (result,) = await self.submit_many([(actor, request)])
        if isinstance(result, DomainError):
            raise result
        return result

    async def submit_many(
        self, requests: Sequence[tuple[Actor, SubmitRequest]]
    ) -> list[DeliveryView | DomainError]:
        """Queue several deliveries in one transaction (for batching concurrent requests).

        Returns, per request and in order, the stored delivery's view or the error that
        refused it; refused requests write nothing, the others are stored together.
        The open queue is read once, in the transaction; the new deliveries are added to
        it and the whole is ranked once for the batch, after the commit.
        """
        now = self.clock.now()
        results: list[DeliveryView | DomainError | None] = [None] * len(requests)
        stored: list[tuple[int, Delivery]] = []
        pending: list[tuple[int, Actor, SubmitRequest, Delivery, list[NewEvent]]] = []
        async with self.store.transaction() as unit:
            entries = await unit.open_entries()
            robot_rooms = await self._robot_room_set(unit)
            open_count = len(entries)
            open_by_user = Counter(e.user_id for e in entries)
            plans: dict[str, tuple[LibraryEntry | None, tuple[Any, ...] | None]] = {}
            for index, (actor, request) in enumerate(requests):
                try:
                    self._check_request(request, now)
                    if open_count >= self.settings.max_queue:
                        raise QueueFull(
                            f"the queue holds {open_count} open deliveries, its maximum; "
                            "try again when some are finished"
                        )
                    quota = self.settings.max_open_per_user
                    if not actor.is_operator and open_by_user[actor.user_id] >= quota:
                        raise QuotaExceeded(
                            f"you have {open_by_user[actor.user_id]} open deliveries, the most "
                            "one member may have; wait until some are done, or cancel one"
                        )
                    if request.command not in plans:
                        entry = await unit.latest_library(request.command)
                        subtasks = (
                            None
                            if entry is None
                            else lib.parse_definition(entry.definition, self.rooms)
                        )
                        plans[request.command] = (entry, subtasks)
                    entry, subtasks = plans[request.command]
                    plan = (
                        None
                        if entry is None or subtasks is None
                        else lib.expand(
                            request.command,
                            entry.version,
                            subtasks,
                            from_room=request.from_room,
                            to_room=request.to_room,
                        )
                    )
                except DomainError as error:
                    results[index] = error
                    continue
                delivery = Delivery(
                    id=0,
                    user_id=actor.user_id,
                    command=request.command,
                    from_room=request.from_room,
                    to_room=request.to_room,
                    deadline=request.deadline,
                    note=request.note,
                    created_at=now,
                    updated_at=now,
                    status=DeliveryStatus.NEEDS_INPUT if plan is None else DeliveryStatus.QUEUED,
                )
                planned: list[NewEvent] = []
                if plan is not None:  # planned before the insert, so one INSERT carries it
                    self._apply_plan(delivery, plan, now, planned)
                pending.append((index, actor, request, delivery, planned))
                open_count += 1
                open_by_user[actor.user_id] += 1
            # One insert for the batch; events follow with the ids it assigned, in order.
            added = await unit.add_deliveries([d for _, _, _, d, _ in pending])
            events: list[NewEvent] = []
            for (index, actor, request, _, planned), delivery in zip(pending, added, strict=True):
                events.append(
                    NewEvent(
                        delivery.id,
                        EventKind.SUBMITTED,
                        now,
                        {
                            "command": request.command,
                            "from_room": request.from_room,
                            "to_room": request.to_room,
                            "deadline": request.deadline.isoformat(),
                        },
                        actor_id=actor.user_id,
                    )
                )
                if delivery.status is DeliveryStatus.NEEDS_INPUT:
                    events.append(self._needs_input_event(delivery, now))
                events.extend(replace(e, delivery_id=delivery.id) for e in planned)
                stored.append((index, delivery))
            await unit.append_events(events)
        if stored:
            entries.extend(entry_of(d) for _, d in stored if not d.status.is_terminal)
            positions = Ranking.positions_of(
                entries, {d.id for _, d in stored}, now, robot_rooms, self.weights
            )
            for index, delivery in stored:
                results[index] = self._view(delivery, positions, now)
        return [r for r in results if r is not None]

    async def get(
        self,
        actor: Actor,
        delivery_id: int,
        *,
        events_limit: int = 1000,
        events_before: int | None = None,
    ) -> DeliveryView:
        """One delivery with its priority breakdown, position, sequence and history.

        The history is the newest ``events_limit`` events (with ids below
        ``events_before`` when given, to page back), oldest first.
        Raises :class:`NotFound` when it does not exist or belongs to another member.
        """
        now = self.clock.now()
        async with self.store.snapshot() as unit:
            delivery = await self._visible(unit, actor, delivery_id)
            ranking = await self._ranking(unit, now)
            events = await unit.events_for(delivery_id, limit=events_limit, before=events_before)
            pickup = (await unit.pickup_times([delivery_id] if delivery.from_room else [])).get(
                delivery_id
            )
        view = self._view(delivery, ranking.positions(), now, events=events)
        return replace(view, picked_up_at=pickup)

    async def list_deliveries(
        self,
        actor: Actor,
        *,
        mine: bool = False,
        status: DeliveryStatus | None = None,
        limit: int = 100,
        offset: int = 0,
        filters: HistoryFilter | None = None,
    ) -> list[DeliveryView]:
        """Deliveries newest first, without histories, narrowed by ``filters``.

        Members only ever see their own (``mine`` is implied); operators see all unless
        ``mine`` (or a text search, ``filters.q``: notes are searched in one's own).
        ``limit`` is clamped to 1..1000.  A bad filter raises :class:`ValidationFailed`.
        """
        now = self.clock.now()
        filters = filters or HistoryFilter()
        filters.check(self.rooms)
        own = mine or not actor.is_operator or filters.q is not None
        async with self.store.snapshot() as unit:
            deliveries = await unit.list_deliveries(
                user_id=actor.user_id if own else None,
                status=status,
                limit=max(1, min(limit, 1000)),
                offset=max(0, offset),
                **filters.store_kwargs(),
            )
            pickups = await unit.pickup_times([d.id for d in deliveries if d.from_room])
            ranking = await self._ranking(unit, now)
        positions = ranking.positions()
        return [
            replace(self._view(d, positions, now), picked_up_at=pickups.get(d.id))
            for d in deliveries
        ]

    async def feedback(
        self, actor: Actor, delivery_id: int, kind: FeedbackKind, note: str | None = None
    ) -> DeliveryView:
        """Apply Wait, Critical or Minor to an open delivery (the last feedback counts).

        Wait holds the task for ``hold_timeout_s`` (an active task pauses: its robot
        keeps it and stops at a safe point); Critical and Minor release a hold and set
        f of Eq (4).  Raises :class:`NotFound`, :class:`InvalidTransition` (finished
        task) or :class:`ValidationFailed` (note too long).
        """
        self._check_note(note)
        now = self.clock.now()
        async with self.store.transaction() as unit:
            delivery = await self._visible(unit, actor, delivery_id, for_update=True)
            if delivery.status.is_terminal:
                raise InvalidTransition(
                    f"delivery {delivery_id} is {delivery.status.value}; "
                    "feedback is only for open deliveries",
                    field="kind",
                )
            entries = await unit.open_entries()
            rooms = await self._robot_room_set(unit)
            before = self._components_of(entries, delivery.id, now, rooms)
            events = [
                NewEvent(
                    delivery.id,
                    EventKind.FEEDBACK,
                    now,
                    {"kind": kind.value, "note": note},
                    actor_id=actor.user_id,
                )
            ]
            delivery.feedback = kind
            delivery.feedback_at = now
            if kind is FeedbackKind.WAIT:
                delivery.hold_until = now + timedelta(seconds=self.settings.hold_timeout_s)
                events.append(
                    NewEvent(
                        delivery.id,
                        EventKind.HELD,
                        now,
                        {"until": delivery.hold_until.isoformat()},
                        actor_id=actor.user_id,
                    )
                )
                if delivery.status is DeliveryStatus.ACTIVE:
                    events.append(
                        NewEvent(
                            delivery.id,
                            EventKind.PAUSED,
                            now,
                            {"robot_id": delivery.robot_id},
                            robot_id=delivery.robot_id,
                        )
                    )
                if delivery.status in (DeliveryStatus.QUEUED, DeliveryStatus.ACTIVE):
                    delivery.status = DeliveryStatus.WAITING
            else:
                if delivery.hold_until is not None:
                    events.append(
                        NewEvent(
                            delivery.id,
                            EventKind.HOLD_RELEASED,
                            now,
                            {"reason": kind.value},
                            actor_id=actor.user_id,
                        )
                    )
                delivery.hold_until = None
                if delivery.status is DeliveryStatus.WAITING:
                    delivery.status = (
                        DeliveryStatus.ACTIVE if delivery.robot_id else DeliveryStatus.QUEUED
                    )
            delivery.updated_at = now
            after_entries = [entry_of(delivery) if e.id == delivery.id else e for e in entries]
            after = self._components_of(after_entries, delivery.id, now, rooms)
            events.append(self._priority_event(delivery, before, after, now, f"feedback {kind}"))
            if after is not None:
                delivery.priority = after.total
            await unit.save_delivery(delivery)
            await unit.append_events(events)
            ranking = Ranking.compute(after_entries, now, rooms, self.weights)
        return self._view(delivery, ranking.positions(), now)

    async def cancel(self, actor: Actor, delivery_id: int) -> DeliveryView:
        """Cancel an open delivery (its robot, if any, loses the lease at its next report).

        Raises :class:`NotFound` or :class:`InvalidTransition` (already finished or
        cancelled).
        """
        now = self.clock.now()
        async with self.store.transaction() as unit:
            delivery = await self._visible(unit, actor, delivery_id, for_update=True)
            if delivery.status.is_terminal:
                raise InvalidTransition(
                    f"delivery {delivery_id} is already {delivery.status.value}", field="status"
                )
            was = delivery.status
            delivery.status = DeliveryStatus.CANCELLED
            delivery.finished_at = now
            delivery.lease_expires_at = None
            delivery.suspended = False
            delivery.next_room = None
            delivery.updated_at = now
            await unit.save_delivery(delivery)
            await unit.append_events(
                [
                    NewEvent(
                        delivery.id,
                        EventKind.CANCELLED,
                        now,
                        {"was": was.value, "robot_id": delivery.robot_id},
                        actor_id=actor.user_id,
                    )
                ]
            )
        return self._view(delivery, {}, now)

    async def supply_sequence(
        self, actor: Actor, delivery_id: int, definition: Mapping[str, Any]
    ) -> DeliveryView:
        """Answer a ``needs_input`` request: the module sequence for the command.

        Validates ``definition`` (library format), stores it as the command's next
        library version, plans this delivery (and every other ``needs_input`` delivery
        of the same command that the definition can plan) and makes it dispatchable.
        Raises :class:`NotFound`, :class:`InvalidTransition` (not ``needs_input``) or
        :class:`ValidationFailed` (field ``definition…``).
        """
        now = self.clock.now()
        async with self.store.transaction() as unit:
            delivery = await self._visible(unit, actor, delivery_id, for_update=True)
            if delivery.status is not DeliveryStatus.NEEDS_INPUT:
                raise InvalidTransition(
                    f"delivery {delivery_id} is {delivery.status.value}, not needs_input",
                    field="status",
                )
            subtasks = lib.parse_definition(definition, self.rooms)
            lib.expand(
                delivery.command,
                0,
                subtasks,
                from_room=delivery.from_room,
                to_room=delivery.to_room,
            )
            entry = await unit.add_library_version(
                delivery.command,
                definition,
                at=now,
                created_by=actor.user_id,
                reason=f"supplied for delivery {delivery_id}",
            )
            events = [self._library_event(entry, delivery.id, actor)]
            await self._plan_waiting(unit, entry, subtasks, now, events, first=delivery)
            await unit.append_events(events)
            ranking = await self._ranking(unit, now)
            refreshed = await unit.get_delivery(delivery_id)
        assert refreshed is not None
        return self._view(refreshed, ranking.positions(), now)

    async def library(self) -> list[LibraryEntry]:
        """The newest version of every command's library entry."""
        async with self.store.snapshot() as unit:
            return await unit.library()

    async def put_library(
        self,
        actor: Actor,
        command: str,
        definition: Mapping[str, Any],
        reason: str | None = None,
    ) -> LibraryEntry:
        """Store a new version of a command's definition (operators only).

        Tasks already planned keep the version they were planned with; ``needs_input``
        tasks of the command are planned with the new one.  Raises
        :class:`PermissionDenied` or :class:`ValidationFailed`.
        """
        if not actor.is_operator:
            raise PermissionDenied("only operators change the library")
        lib.validate_command_name(command)
        self._check_note(reason, field="reason")
        now = self.clock.now()
        async with self.store.transaction() as unit:
            subtasks = lib.parse_definition(definition, self.rooms)
            entry = await unit.add_library_version(
                command, definition, at=now, created_by=actor.user_id, reason=reason
            )
            events = [self._library_event(entry, None, actor)]
            await self._plan_waiting(unit, entry, subtasks, now, events)
            await unit.append_events(events)
        return entry

    async def queue(self) -> list[QueueItem]:
        """Every open delivery in dispatch order, with position and priority components.

        The location term of Eq (4) counts when any robot is in the task's departure
        room (each robot's own claim uses only its own room).
        """
        now = self.clock.now()
        async with self.store.snapshot() as unit:
            ranking = await self._ranking(unit, now)
        items: list[QueueItem] = []
        for position, i in enumerate(ranking.order, start=1):
            e = ranking.entries[i]
            items.append(
                QueueItem(
                    position=position,
                    delivery_id=e.id,
                    user_id=e.user_id,
                    command=e.command,
                    from_room=e.from_room,
                    to_room=e.to_room,
                    deadline=e.deadline,
                    status=e.status,
                    feedback=e.feedback,
                    robot_id=e.robot_id,
                    late=e.late or now > e.deadline,
                    dispatch=ranking.classes[i],
                    priority=ranking.components[i],
                )
            )
        return items

    async def events_since(self, after_id: int, *, limit: int = 1000) -> list[EventRecord]:
        """Events with ``id > after_id``, oldest first (the SSE stream's source)."""
        async with self.store.snapshot() as unit:
            return await unit.events_since(after_id, limit=limit)

    # -----------------------------------------------------------------------------------
    # Robots' side

    async def claim(
        self, robot_id: str, robot_room: str | None, *, lease_s: float | None = None
    ) -> Assignment | None:
        """The module ``robot_id`` should run now, under a fresh lease; None: park.

        A robot that already holds tasks (e.g. after a restart) gets its own current
        task back — or resumes one it suspended — with a new ``lease_token``, which
        fences any older process of the same robot.  Otherwise it claims the top ready
        task in dispatch order for a robot in ``robot_room`` (``SKIP LOCKED``: a task
        another robot is claiming at the same moment is passed over).
        """
        now = self.clock.now()
        lease = timedelta(seconds=lease_s or self.settings.lease_s)
        async with self.store.transaction() as unit:
            await unit.ensure_robot(robot_id, now)
            events: list[NewEvent] = []
            await self._release_expired_holds(unit, now, events)
            held = await unit.held_by(robot_id)
            current = next((d for d in held if not d.suspended), None)
            if current is not None:
                assignment = self._take(
                    current, robot_id, robot_room, now, lease, "reclaimed", events
                )
                self._renew(held, now, lease)
                await self._save_all(unit, held)
                if assignment is not None:
                    await unit.append_events(events)
                    return assignment
                held = [d for d in held if not d.status.is_terminal]
            _, assignment = await self._next_work(
                unit, robot_id, robot_room, held, None, now, lease, events
            )
            await unit.append_events(events)
            return assignment

    async def report(
        self, robot_id: str, delivery_id: int, lease_token: int, event: CheckEvent
    ) -> Directive:
        """Record a check event for the robot's current task and say what to run next.

        * :class:`ModuleSucceeded` — the module must be the one the task is at
          (else :class:`ReportMismatch`: a duplicate); its steps are learned as a
          travel cost; the task advances, records a checkpoint after a subtask, and is
          done after the last one.
        * :class:`ModuleStuck` — the module is retried, and after ``max_attempts``
          stuck reports in one subtask the task fails with the reason.
        * :class:`RoomRecognised`, :class:`DoorChanged` — position and world news.

        Then Eq (5) is evaluated (switch to a task found where the robot is), a task
        left earlier is resumed when the current one reaches a checkpoint, or the next
        task is claimed when the robot holds nothing.  Raises :class:`LeaseLost`.
        """
        now = self.clock.now()
        lease = timedelta(seconds=self.settings.lease_s)
        async with self.store.transaction() as unit:
            events: list[NewEvent] = []
            await self._release_expired_holds(unit, now, events)
            held = await unit.held_by(robot_id)
            current = self._fenced(held, robot_id, delivery_id, lease_token, now)
            # A report is proof of life: it renews the robot's leases like a heartbeat.
            self._renew(held, now, lease)
            robot_room = event.robot_room
            self._mark_late(current, now, events)
            finished: list[int] = []
            at_boundary = False
            if isinstance(event, ModuleSucceeded | ModuleStuck):
                self._check_position(current, event.subtask_index, event.module_index)
            if isinstance(event, ModuleSucceeded):
                at_boundary = await self._module_succeeded(unit, current, event, now, events)
            elif isinstance(event, ModuleStuck):
                self._module_stuck(current, event, now, events)
            elif isinstance(event, DoorChanged):
                events.append(
                    NewEvent(
                        current.id,
                        EventKind.DOOR_CHANGED,
                        now,
                        {"room": event.room, "open": event.open},
                        robot_id=robot_id,
                    )
                )
            else:
                assert isinstance(event, RoomRecognised)
            if current.status.is_terminal:
                finished.append(current.id)
            current.updated_at = now
            await self._save_all(unit, held)
            still_held = [d for d in held if not d.status.is_terminal]
            active = None if current.status.is_terminal else current
            decision, assignment = await self._next_work(
                unit,
                robot_id,
                robot_room,
                still_held,
                active,
                now,
                lease,
                events,
                at_boundary=at_boundary or active is None,
                evaluate=True,
                continue_reason=RETRY if isinstance(event, ModuleStuck) else "continued",
            )
            await unit.append_events(events)
        return Directive(assignment=assignment, decision=decision, finished=tuple(finished))

    async def heartbeat(
        self, robot_id: str, delivery_id: int, lease_token: int, *, lease_s: float | None = None
    ) -> LeaseStatus:
        """Renew the leases of every task the robot holds; say whether Wait holds it.

        Raises :class:`LeaseLost` when the robot's claim on ``delivery_id`` is no
        longer valid (expired, superseded, cancelled).
        """
        now = self.clock.now()
        lease = timedelta(seconds=lease_s or self.settings.lease_s)
        async with self.store.transaction() as unit:
            events: list[NewEvent] = []
            await self._release_expired_holds(unit, now, events)
            held = await unit.held_by(robot_id)
            current = self._fenced(held, robot_id, delivery_id, lease_token, now)
            self._mark_late(current, now, events)
            self._renew(held, now, lease)
            await self._save_all(unit, held)
            await unit.append_events(events)
        return LeaseStatus(
            delivery_id=current.id,
            lease_token=current.lease_token,
            lease_expires_at=now + lease,
            paused=current.status is DeliveryStatus.WAITING,
            status=current.status,
        )

    async def fail(
        self, robot_id: str, delivery_id: int, lease_token: int, reason: str
    ) -> Directive:
        """Give up the robot's current task with ``reason``; answer with the next work."""
        if not reason.strip():
            raise ValidationFailed("a failure needs a reason", field="reason")
        self._check_note(reason, field="reason")
        now = self.clock.now()
        lease = timedelta(seconds=self.settings.lease_s)
        async with self.store.transaction() as unit:
            events: list[NewEvent] = []
            held = await unit.held_by(robot_id)
            current = self._fenced(held, robot_id, delivery_id, lease_token, now)
            self._finish(current, DeliveryStatus.FAILED, now, events, reason=reason)
            await unit.save_delivery(current)
            rest = [d for d in held if d.id != current.id]
            decision, assignment = await self._next_work(
                unit, robot_id, None, rest, None, now, lease, events, at_boundary=True
            )
            await unit.append_events(events)
        return Directive(assignment=assignment, decision=decision, finished=(current.id,))

    async def release(self, robot_id: str, delivery_id: int, lease_token: int) -> None:
        """Give every task the robot holds back to the queue (orderly shutdown).

        Each keeps its checkpoint, rolled back to before a pick-up whose object the
        robot would take away with it.
        """
        now = self.clock.now()
        async with self.store.transaction() as unit:
            held = await unit.held_by(robot_id)
            self._fenced(held, robot_id, delivery_id, lease_token, now)
            events: list[NewEvent] = []
            for d in held:
                rolled = d.checkpoint
                if d.sequence is not None:
                    rolled = lib.safe_checkpoint(d.sequence, d.checkpoint)
                d.checkpoint = rolled
                d.module_index = 0
                d.next_room = lib.next_room(d.sequence, d.checkpoint)
                d.robot_id = None
                d.lease_expires_at = None
                d.suspended = False
                d.status = (
                    DeliveryStatus.WAITING
                    if d.status is DeliveryStatus.WAITING
                    else DeliveryStatus.QUEUED
                )
                d.updated_at = now
                events.append(
                    NewEvent(
                        d.id,
                        EventKind.RELEASED,
                        now,
                        {"checkpoint": d.checkpoint},
                        robot_id=robot_id,
                    )
                )
            await self._save_all(unit, held)
            await unit.append_events(events)

    # -----------------------------------------------------------------------------------
    # Dispatch internals

    async def _next_work(
        self,
        unit: QueueUnit,
        robot_id: str,
        robot_room: str | None,
        held: list[Delivery],
        current: Delivery | None,
        now: datetime,
        lease: timedelta,
        events: list[NewEvent],
        *,
        at_boundary: bool = True,
        evaluate: bool = False,
        continue_reason: str = "continued",
    ) -> tuple[SwitchDecision | None, Assignment | None]:
        """Decide the robot's next module: switch (Eq 5), resume, continue or claim.

        ``held`` are the robot's open tasks (``current`` among them unless None).
        Saves every delivery it changes.
        """
        decision: SwitchDecision | None = None
        if current is not None and current.status is DeliveryStatus.WAITING:
            # A held task pauses where it is; nothing else is decided until it resumes.
            return None, self._assignment(current, "continued")
        if evaluate and current is not None:
            decision = await self._evaluate_switch(unit, robot_room, held, now)
            if decision.switch and decision.to_task is not None:
                target = await unit.claim_candidate(decision.to_task, now)
                if target is not None:
                    current.suspended = True
                    current.module_index = 0
                    current.updated_at = now
                    events.append(
                        NewEvent(
                            current.id,
                            EventKind.SWITCHED_OUT,
                            now,
                            decision.to_json(),
                            robot_id=robot_id,
                        )
                    )
                    events.append(
                        NewEvent(
                            target.id,
                            EventKind.SWITCHED_IN,
                            now,
                            decision.to_json(),
                            robot_id=robot_id,
                        )
                    )
                    assignment = self._take(
                        target, robot_id, robot_room, now, lease, "switched", events
                    )
                    self._renew(held, now, lease)
                    await self._save_all(unit, [*held, target])
                    return decision, assignment
            elif decision.declined:
                events.append(
                    NewEvent(
                        current.id,
                        EventKind.SWITCH_DECLINED,
                        now,
                        decision.to_json(),
                        robot_id=robot_id,
                    )
                )
        if evaluate and current is None and self.settings.adjustment:
            # A boundary (the robot finished here): Eq (5)'s natural next.  A bare claim
            # keeps Eq (3)-(4)'s order.
            chained = await self._natural_next(unit, robot_id, robot_room, held, now, lease, events)
            if chained is not None:
                if chained[1] is not None:
                    return chained
                decision = chained[0]
        # A suspended task that Wait holds stays where it is until its hold ends.
        suspended = [
            d
            for d in held
            if d.suspended and d is not current and d.status is DeliveryStatus.ACTIVE
        ]
        if current is not None and robot_room is not None and current.next_room == robot_room:
            # Work here first: the current task is not left where its next subtask is.
            suspended = []
        if at_boundary and suspended:
            choice = await self._resume_choice(unit, robot_room, held, current, now)
            if choice is not None:
                resumed = next(d for d in suspended if d.id == choice.id)
                if current is not None:
                    current.suspended = True
                    current.module_index = 0
                    current.updated_at = now
                resumed.suspended = False
                events.append(
                    NewEvent(
                        resumed.id,
                        EventKind.RESUMED,
                        now,
                        {"checkpoint": resumed.checkpoint, "after": current and current.id},
                        robot_id=robot_id,
                    )
                )
                assignment = self._take(
                    resumed, robot_id, robot_room, now, lease, "resumed", events
                )
                self._renew(held, now, lease)
                await self._save_all(unit, held)
                if assignment is None:
                    rest = [d for d in held if not d.status.is_terminal]
                    current_rest = next((d for d in rest if not d.suspended), None)
                    return await self._next_work(
                        unit, robot_id, robot_room, rest, current_rest, now, lease, events
                    )
                return decision, assignment
        if current is not None:
            assignment = self._enter(current, robot_room, now, events, continue_reason)
            if assignment is None:
                # Skipping modules finished the task (the robot already was there).
                await unit.save_delivery(current)
                rest = [d for d in held if d is not current]
                return await self._next_work(
                    unit, robot_id, robot_room, rest, None, now, lease, events
                )
            await unit.save_delivery(current)
            return decision, assignment
        return decision, await self._claim_fresh(
            unit, robot_id, robot_room, held, now, lease, events
        )

    async def _resume_choice(
        self,
        unit: QueueUnit,
        robot_room: str | None,
        held: list[Delivery],
        current: Delivery | None,
        now: datetime,
    ) -> HeldTask | None:
        """The suspended task to resume now, if any (None: claim or continue instead).

        The highest-P' suspended task that fits the gripper, unless a ready Critical task
        is waiting and the suspended one is not: Critical beats everything.
        """
        suspended = [
            d
            for d in held
            if d.suspended and d is not current and d.status is DeliveryStatus.ACTIVE
        ]
        if not suspended:
            return None
        load = robot_load([self._held_task(d, current=d is current) for d in held])
        choice = pick_resume(
            [self._held_task(d, current=False) for d in suspended],
            {d.id: d.priority for d in suspended},
            load,
            self.settings.gripper_capacity,
        )
        if choice is None or choice.critical:
            return choice
        ranking = await self._ranking_for(unit, now, robot_room)
        for delivery_id in ranking.ready():
            _, components, _ = ranking.positions()[delivery_id]
            if components.feedback > 0:
                return None  # a Critical task waits in the queue: claim it first
            break
        return choice

    async def _next_up(
        self,
        unit: QueueUnit,
        robot_room: str | None,
        held: list[Delivery],
        now: datetime,
        ranking: Ranking,
    ) -> HeldTask | None:
        """What Eq (3)-(4) would run next with no current task: resume, else claim."""
        resume = await self._resume_choice(unit, robot_room, held, None, now)
        if resume is not None:
            return resume
        load = robot_load([self._held_task(d, current=False) for d in held])
        for delivery_id in ranking.ready():
            d = await unit.get_delivery(delivery_id)
            if d is None or d.sequence is None:
                continue
            subtask = lib.next_subtask(d.sequence, d.checkpoint)
            if subtask is not None and lib.fits_gripper(
                subtask, load, self.settings.gripper_capacity
            ):
                return self._held_task(d, current=False)
        return None

    async def _natural_next(
        self,
        unit: QueueUnit,
        robot_id: str,
        robot_room: str | None,
        held: list[Delivery],
        now: datetime,
        lease: timedelta,
        events: list[NewEvent],
    ) -> tuple[SwitchDecision, Assignment | None] | None:
        """Eq (5) at a boundary: claim a task that starts where the robot is, or not.

        None when there is no candidate in the robot's room (nothing to decide);
        otherwise the decision and, when it switched, the chained task's assignment.
        """
        found = [] if robot_room is None else await unit.queued_at(robot_room)
        if not found:
            return None
        ranking = await self._ranking_for(unit, now, robot_room)
        priorities = {i: c.total for i, (_, c, _) in ranking.positions().items()}
        next_up = await self._next_up(unit, robot_room, held, now, ranking)
        decision = decide_next(
            robot_room=robot_room,
            held=[self._held_task(d, current=False) for d in held],
            next_up=next_up,
            candidates=self._candidates(found, priorities),
            now=now,
            costs=TravelCosts(await unit.travel_costs()),
            step_s=self.settings.step_s,
            threshold_s=self.settings.slack_threshold_s,
            capacity=self.settings.gripper_capacity,
            enabled=self.settings.adjustment,
        )
        if decision.switch and decision.to_task is not None:
            switched_in = NewEvent(
                decision.to_task, EventKind.SWITCHED_IN, now, decision.to_json(), robot_id=robot_id
            )
            assignment = await self._claim_fresh(
                unit,
                robot_id,
                robot_room,
                held,
                now,
                lease,
                events,
                only=(decision.to_task,),
                reason="chained",
                before=switched_in,
            )
            if assignment is not None:
                return decision, assignment
        for task, _ in decision.declined:
            events.append(
                NewEvent(
                    task, EventKind.SWITCH_DECLINED, now, decision.to_json(), robot_id=robot_id
                )
            )
        return decision, None

    @staticmethod
    def _candidates(found: Sequence[Delivery], priorities: Mapping[int, float]) -> list[Candidate]:
        return [
            Candidate(
                d.id,
                d.sequence,
                d.checkpoint,
                priorities.get(d.id, 0.0),
                critical=d.feedback is FeedbackKind.CRITICAL,
            )
            for d in found
            if d.sequence is not None
        ]

    async def _ranking_for(self, unit: QueueUnit, now: datetime, robot_room: str | None) -> Ranking:
        """The open queue ranked for one robot in ``robot_room``."""
        rooms = {robot_room} if robot_room else set()
        return Ranking.compute(await unit.open_entries(), now, rooms, self.weights)

    async def _claim_fresh(
        self,
        unit: QueueUnit,
        robot_id: str,
        robot_room: str | None,
        held: list[Delivery],
        now: datetime,
        lease: timedelta,
        events: list[NewEvent],
        *,
        only: Collection[int] | None = None,
        reason: str = "claimed",
        before: NewEvent | None = None,
    ) -> Assignment | None:
        """Claim the best ready task for this robot that fits its gripper.

        ``only`` limits the choice to those ids; ``reason`` is the assignment's (a
        take-over says ``taken_over``); ``before`` is an event recorded just before the
        claim's own (the Eq (5) decision that chose the task).
        """
        ranking = await self._ranking_for(unit, now, robot_room)
        positions = ranking.positions()
        load = robot_load([self._held_task(d, current=False) for d in held])
        for delivery_id in ranking.ready():
            if only is not None and delivery_id not in only:
                continue
            candidate = await unit.claim_candidate(delivery_id, now)
            if candidate is None or candidate.sequence is None:
                continue
            previous = candidate.robot_id
            taken_over = previous is not None and previous != robot_id
            was_checkpoint = candidate.checkpoint
            if taken_over:
                # The previous robot's gripper is not ours: redo its pick-up.
                candidate.checkpoint = lib.safe_checkpoint(candidate.sequence, was_checkpoint)
                candidate.module_index = 0
                candidate.next_room = lib.next_room(candidate.sequence, candidate.checkpoint)
            subtask = lib.next_subtask(candidate.sequence, candidate.checkpoint)
            if subtask is None or not lib.fits_gripper(
                subtask, load, self.settings.gripper_capacity
            ):
                continue
            if taken_over:
                events.append(
                    NewEvent(
                        candidate.id,
                        EventKind.TAKEN_OVER,
                        now,
                        {
                            "previous_robot": previous,
                            "checkpoint": candidate.checkpoint,
                            "was_checkpoint": was_checkpoint,
                        },
                        robot_id=robot_id,
                    )
                )
            position, components, _ = positions[candidate.id]
            candidate.priority = components.total
            candidate.suspended = False
            if before is not None:
                events.append(before)
            events.append(
                NewEvent(
                    candidate.id,
                    EventKind.CLAIMED,
                    now,
                    {
                        "robot_id": robot_id,
                        "robot_room": robot_room,
                        "position": position,
                        "components": components.to_json(),
                    },
                    robot_id=robot_id,
                )
            )
            why = "taken_over" if taken_over else reason
            assignment = self._take(candidate, robot_id, robot_room, now, lease, why, events)
            if assignment is None:
                await unit.save_delivery(candidate)
                continue
            await unit.save_delivery(candidate)
            return assignment
        return None

    def _take(
        self,
        d: Delivery,
        robot_id: str,
        robot_room: str | None,
        now: datetime,
        lease: timedelta,
        reason: str,
        events: list[NewEvent],
    ) -> Assignment | None:
        """Make ``d`` the robot's current task under a new fencing token."""
        d.robot_id = robot_id
        d.lease_token += 1
        d.lease_expires_at = now + lease
        d.suspended = False
        if d.status is DeliveryStatus.QUEUED:
            d.status = DeliveryStatus.ACTIVE
        d.updated_at = now
        self._mark_late(d, now, events)
        return self._enter(d, robot_room, now, events, reason)

    def _enter(
        self,
        d: Delivery,
        robot_room: str | None,
        now: datetime,
        events: list[NewEvent],
        reason: str,
    ) -> Assignment | None:
        """The assignment for ``d``'s next module, skipping what the robot need not do.

        At the start of a subtask, leading moves to the room the robot is already in
        are skipped; when that finishes the whole task, ``d`` is done and None is
        returned.
        """
        assert d.sequence is not None
        while d.module_index == 0:
            subtask = lib.next_subtask(d.sequence, d.checkpoint)
            if subtask is None:
                break
            skip = lib.skip_count(subtask, robot_room)
            if skip == 0:
                break
            events.append(
                NewEvent(
                    d.id,
                    EventKind.MODULES_SKIPPED,
                    now,
                    {
                        "subtask": d.checkpoint + 1,
                        "modules": [m.module for m in subtask.modules[:skip]],
                        "robot_room": robot_room,
                    },
                    robot_id=d.robot_id,
                )
            )
            d.module_index = skip
            if skip < len(subtask.modules):
                break
            self._checkpoint(d, now, events)
            if d.status.is_terminal:
                return None
        return self._assignment(d, reason)

    def _assignment(self, d: Delivery, reason: str) -> Assignment:
        assert d.sequence is not None and d.robot_id is not None
        assert d.lease_expires_at is not None
        subtask_index = d.checkpoint + 1
        subtask = d.sequence.subtasks[subtask_index]
        call = subtask.modules[d.module_index]
        return Assignment(
            delivery_id=d.id,
            robot_id=d.robot_id,
            lease_token=d.lease_token,
            lease_expires_at=d.lease_expires_at,
            subtask_index=subtask_index,
            subtask_name=subtask.name,
            module_index=d.module_index,
            module=call.module,
            params=dict(call.params),
            paused=d.status is DeliveryStatus.WAITING,
            carrying=lib.load_after(d.sequence, d.checkpoint, d.module_index) > 0,
            reason=reason,
            from_room=d.from_room,
            to_room=d.to_room,
            deadline=d.deadline,
        )

    async def _evaluate_switch(
        self, unit: QueueUnit, robot_room: str | None, held: list[Delivery], now: datetime
    ) -> SwitchDecision:
        found = [] if robot_room is None else await unit.queued_at(robot_room)
        priorities: dict[int, float] = {}
        if found:
            ranking = await self._ranking_for(unit, now, robot_room)
            priorities = {i: c.total for i, (_, c, _) in ranking.positions().items()}
        costs = TravelCosts(await unit.travel_costs()) if found else TravelCosts()
        return decide_switch(
            robot_room=robot_room,
            held=[self._held_task(d, current=not d.suspended) for d in held],
            candidates=self._candidates(found, priorities),
            now=now,
            costs=costs,
            step_s=self.settings.step_s,
            threshold_s=self.settings.slack_threshold_s,
            capacity=self.settings.gripper_capacity,
            enabled=self.settings.adjustment,
        )

    async def _module_succeeded(
        self,
        unit: QueueUnit,
        d: Delivery,
        event: ModuleSucceeded,
        now: datetime,
        events: list[NewEvent],
    ) -> bool:
        """Advance ``d`` past the module; True when a subtask finished."""
        assert d.sequence is not None
        subtask = d.sequence.subtasks[d.checkpoint + 1]
        call = subtask.modules[d.module_index]
        if event.started_in is not None and event.steps >= 0:
            origin, target = cost_key(call, event.started_in)
            await unit.record_travel(origin, target, float(event.steps))
        events.append(
            NewEvent(
                d.id,
                EventKind.MODULE_DONE,
                now,
                {
                    "subtask": d.checkpoint + 1,
                    "module_index": d.module_index,
                    "module": call.module,
                    "params": dict(call.params),
                    "steps": event.steps,
                    "robot_room": event.robot_room,
                },
                robot_id=d.robot_id,
            )
        )
        d.module_index += 1
        if d.module_index < len(subtask.modules):
            return False
        self._checkpoint(d, now, events)
        return True

    def _checkpoint(self, d: Delivery, now: datetime, events: list[NewEvent]) -> None:
        """Finish the subtask ``d`` is in: move the checkpoint, or complete the task."""
        assert d.sequence is not None
        d.checkpoint += 1
        d.module_index = 0
        d.attempts = 0
        d.next_room = lib.next_room(d.sequence, d.checkpoint)
        events.append(
            NewEvent(
                d.id,
                EventKind.CHECKPOINT,
                now,
                {"checkpoint": d.checkpoint, "subtask": d.sequence.subtasks[d.checkpoint].name},
                robot_id=d.robot_id,
            )
        )
        if lib.is_finished(d.sequence, d.checkpoint):
            self._finish(d, DeliveryStatus.DONE, now, events)

    def _module_stuck(
        self, d: Delivery, event: ModuleStuck, now: datetime, events: list[NewEvent]
    ) -> None:
        assert d.sequence is not None
        call = d.sequence.subtasks[d.checkpoint + 1].modules[d.module_index]
        d.attempts += 1
        if d.attempts >= self.settings.max_attempts:
            reason = (
                f"stuck in {call.module}"
                + (f"(room={call.params['room']})" if "room" in call.params else "")
                + f" {d.attempts} times: {event.reason}"
            )
            self._finish(d, DeliveryStatus.FAILED, now, events, reason=reason)
            return
        events.append(
            NewEvent(
                d.id,
                EventKind.RETRY,
                now,
                {
                    "attempt": d.attempts,
                    "max_attempts": self.settings.max_attempts,
                    "module": call.module,
                    "reason": event.reason,
                },
                robot_id=d.robot_id,
            )
        )

    def _finish(
        self,
        d: Delivery,
        status: DeliveryStatus,
        now: datetime,
        events: list[NewEvent],
        *,
        reason: str | None = None,
    ) -> None:
        self._mark_late(d, now, events)
        d.status = status
        d.finished_at = now
        d.lease_expires_at = None
        d.suspended = False
        d.next_room = None
        d.failure_reason = reason
        d.updated_at = now
        kind = EventKind.DONE if status is DeliveryStatus.DONE else EventKind.FAILED
        events.append(
            NewEvent(
                d.id,
                kind,
                now,
                {"late": d.late, "reason": reason, "robot_id": d.robot_id},
                robot_id=d.robot_id,
            )
        )

    def _fenced(
        self, held: list[Delivery], robot_id: str, delivery_id: int, token: int, now: datetime
    ) -> Delivery:
        """The robot's current task if its claim is valid, else :class:`LeaseLost`."""
        d = next((h for h in held if h.id == delivery_id), None)
        if d is None:
            raise LeaseLost(
                f"robot {robot_id} does not hold delivery {delivery_id} (finished, "
                "cancelled or taken over)",
                reason="not_held",
            )
        if d.lease_token != token:
            raise LeaseLost(
                f"lease token {token} of delivery {delivery_id} is stale (now {d.lease_token})",
                reason="stale",
            )
        if d.lease_expires_at is None or d.lease_expires_at <= now:
            raise LeaseLost(f"the lease on delivery {delivery_id} expired", reason="expired")
        if d.suspended:
            raise LeaseLost(
                f"delivery {delivery_id} is suspended; run the current assignment",
                reason="suspended",
            )
        return d

    @staticmethod
    def _check_position(d: Delivery, subtask_index: int, module_index: int) -> None:
        if (subtask_index, module_index) != (d.checkpoint + 1, d.module_index):
            raise ReportMismatch(
                f"delivery {d.id} is at subtask {d.checkpoint + 1} module {d.module_index}, "
                f"not subtask {subtask_index} module {module_index}",
                field="module_index",
            )

    async def _release_expired_holds(
        self, unit: QueueUnit, now: datetime, events: list[NewEvent]
    ) -> None:
        """Wait holds end at ``hold_until``: the task goes back to queued (or active)."""
        for d in await unit.expired_holds(now):
            d.feedback = None
            d.hold_until = None
            d.status = DeliveryStatus.ACTIVE if d.robot_id else DeliveryStatus.QUEUED
            d.updated_at = now
            await unit.save_delivery(d)
            events.append(NewEvent(d.id, EventKind.HOLD_RELEASED, now, {"reason": "timeout"}))

    def _mark_late(self, d: Delivery, now: datetime, events: list[NewEvent]) -> None:
        if not d.late and now > d.deadline:
            d.late = True
            overdue = (now - d.deadline).total_seconds()
            events.append(
                NewEvent(
                    d.id,
                    EventKind.LATE,
                    now,
                    {"deadline": d.deadline.isoformat(), "overdue_s": round(overdue, 3)},
                    robot_id=d.robot_id,
                )
            )

    @staticmethod
    def _held_task(d: Delivery, *, current: bool) -> HeldTask:
        assert d.sequence is not None
        return HeldTask(
            id=d.id,
            deadline=d.deadline,
            plan=d.sequence,
            checkpoint=d.checkpoint,
            module_index=d.module_index,
            current=current,
            critical=d.feedback is FeedbackKind.CRITICAL,
        )

    @staticmethod
    def _renew(held: Sequence[Delivery], now: datetime, lease: timedelta) -> None:
        for d in held:
            if not d.status.is_terminal:
                d.lease_expires_at = now + lease

    @staticmethod
    async def _save_all(unit: QueueUnit, deliveries: Sequence[Delivery]) -> None:
        for d in deliveries:
            await unit.save_delivery(d)

    # -----------------------------------------------------------------------------------
    # Users' side internals

    def _check_request(self, request: SubmitRequest, now: datetime) -> None:
        lib.validate_command_name(request.command)
        valid = ", ".join(sorted(self.rooms))
        if request.to_room not in self.rooms:
            raise ValidationFailed(
                f"unknown room {request.to_room!r}; valid: {valid}", field="to_room"
            )
        if request.from_room is not None and request.from_room not in self.rooms:
            raise ValidationFailed(
                f"unknown room {request.from_room!r}; valid: {valid}", field="from_room"
            )
        if request.from_room == request.to_room:
            raise ValidationFailed("must differ from from_room", field="to_room")
        if request.deadline.tzinfo is None:
            raise ValidationFailed("must include a time zone", field="deadline")
        if request.deadline <= now:
            raise ValidationFailed("must be in the future", field="deadline")
        horizon = timedelta(seconds=self.settings.max_deadline_horizon_s)
        if request.deadline > now + horizon:
            raise ValidationFailed(f"must be within {horizon.days} days from now", field="deadline")
        self._check_note(request.note)

    @staticmethod
    def _check_note(note: str | None, *, field: str = "note") -> None:
        if note is not None and len(note) > MAX_NOTE_LENGTH:
            raise ValidationFailed(f"at most {MAX_NOTE_LENGTH} characters", field=field)

    def _apply_plan(self, d: Delivery, plan: Plan, now: datetime, events: list[NewEvent]) -> None:
        held = d.feedback is FeedbackKind.WAIT and d.hold_until is not None and now < d.hold_until
        d.sequence = plan
        d.library_version = plan.version
        d.checkpoint = -1
        d.module_index = 0
        d.next_room = lib.next_room(plan, -1)
        d.status = DeliveryStatus.WAITING if held else DeliveryStatus.QUEUED
        d.updated_at = now
        events.append(
            NewEvent(
                d.id,
                EventKind.PLANNED,
                now,
                {
                    "library_version": plan.version,
                    "subtasks": [s.name for s in plan.subtasks],
                    "modules": sum(len(s.modules) for s in plan.subtasks),
                },
            )
        )

    @staticmethod
    def _needs_input_event(d: Delivery, now: datetime) -> NewEvent:
        return NewEvent(
            d.id,
            EventKind.NEEDS_INPUT,
            now,
            {
                "command": d.command,
                "user_id": d.user_id,
                "message": f"no library entry for command {d.command!r}: send the module "
                "sequence to use (subtasks of navigate, go_to_room, find_object, "
                "release_object)",
            },
        )

    @staticmethod
    def _library_event(entry: LibraryEntry, delivery_id: int | None, actor: Actor) -> NewEvent:
        return NewEvent(
            delivery_id,
            EventKind.LIBRARY_UPDATED,
            entry.created_at,
            {"command": entry.command, "version": entry.version, "reason": entry.reason},
            actor_id=actor.user_id,
        )

    async def _plan_waiting(
        self,
        unit: QueueUnit,
        entry: LibraryEntry,
        subtasks: tuple[Any, ...],
        now: datetime,
        events: list[NewEvent],
        *,
        first: Delivery | None = None,
    ) -> None:
        """Plan every ``needs_input`` delivery of ``entry.command`` with the new version."""
        waiting = await unit.list_deliveries(
            status=DeliveryStatus.NEEDS_INPUT, command=entry.command, limit=10_000
        )
        if first is not None and all(d.id != first.id for d in waiting):
            waiting.append(first)
        for d in waiting:
            try:
                plan = lib.expand(
                    entry.command, entry.version, subtasks, from_room=d.from_room, to_room=d.to_room
                )
            except ValidationFailed:
                continue  # this one needs a departure room the definition cannot fill
            self._apply_plan(d, plan, now, events)
            await unit.save_delivery(d)

    async def _visible(
        self, unit: QueueUnit, actor: Actor, delivery_id: int, *, for_update: bool = False
    ) -> Delivery:
        delivery = await unit.get_delivery(delivery_id, for_update=for_update)
        if delivery is None or not actor.may_act_on(delivery.user_id):
            raise NotFound(f"no delivery {delivery_id}", field="id")
        return delivery

    async def _robot_room_set(self, unit: QueueUnit) -> set[str]:
        return {room for room in (await unit.robot_rooms()).values() if room is not None}

    async def _ranking(self, unit: QueueUnit, now: datetime) -> Ranking:
        entries = await unit.open_entries()
        return Ranking.compute(entries, now, await self._robot_room_set(unit), self.weights)

    def _components_of(
        self, entries: list[QueueEntry], delivery_id: int, now: datetime, rooms: set[str]
    ) -> PriorityComponents | None:
        if not any(e.id == delivery_id for e in entries):
            return None
        positions = Ranking.compute(entries, now, rooms, self.weights).positions()
        return positions[delivery_id][1]

    @staticmethod
    def _priority_event(
        d: Delivery,
        before: PriorityComponents | None,
        after: PriorityComponents | None,
        now: datetime,
        cause: str,
    ) -> NewEvent:
        return NewEvent(
            d.id,
            EventKind.PRIORITY_CHANGED,
            now,
            {
                "cause": cause,
                "before": None if before is None else before.to_json(),
                "after": None if after is None else after.to_json(),
            },
        )

    def _view(
        self,
        d: Delivery,
        positions: Mapping[int, tuple[int, PriorityComponents, DispatchClass]],
        now: datetime,
        *,
        events: Sequence[EventRecord] = (),
    ) -> DeliveryView:
        ranked = None if d.status.is_terminal else positions.get(d.id)
        return DeliveryView(
            id=d.id,
            user_id=d.user_id,
            command=d.command,
            from_room=d.from_room,
            to_room=d.to_room,
            deadline=d.deadline,
            note=d.note,
            created_at=d.created_at,
            updated_at=d.updated_at,
            status=d.status,
            feedback=d.feedback,
            hold_until=d.hold_until,
            late=d.late or (not d.status.is_terminal and now > d.deadline),
            attempts=d.attempts,
            failure_reason=d.failure_reason,
            finished_at=d.finished_at,
            robot_id=d.robot_id,
            checkpoint=d.checkpoint,
            module_index=d.module_index,
            library_version=d.library_version,
            sequence=self._sequence_view(d),
            priority=None if ranked is None else ranked[1],
            position=None if ranked is None else ranked[0],
            dispatch=None if ranked is None else ranked[2],
            events=tuple(events),
        )

    @staticmethod
    def _sequence_view(d: Delivery) -> tuple[SubtaskView, ...]:
        if d.sequence is None:
            return ()
        views: list[SubtaskView] = []
        for s_index, subtask in enumerate(d.sequence.subtasks):
            modules: list[ModuleView] = []
            for m_index, call in enumerate(subtask.modules):
                if s_index <= d.checkpoint or (
                    s_index == d.checkpoint + 1 and m_index < d.module_index
                ):
                    state = ModuleState.DONE
                elif (
                    s_index == d.checkpoint + 1
                    and m_index == d.module_index
                    and d.status in (DeliveryStatus.ACTIVE, DeliveryStatus.WAITING)
                    and d.robot_id is not None
                ):
                    state = ModuleState.CURRENT
                else:
                    state = ModuleState.PENDING
                modules.append(ModuleView(call.module, dict(call.params), state))
            views.append(
                SubtaskView(
                    index=s_index,
                    name=subtask.name,
                    done=s_index <= d.checkpoint,
                    modules=tuple(modules),
                )
            )
        return tuple(views)


__all__ = ["DEFAULT_ROOMS", "QueueService", "Ranking", "entry_of", "weights_from"]
