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
from dataclasses import replace
from datetime import datetime, timedelta
from typing import Any

from app.core.clock import Clock
from app.core.config import PlannerSettings
from app.core.limits import MAX_NOTE_LENGTH
from app.core.modules import ModuleName
from app.core.robot_state import RobotState
from app.scheduler import library as lib
from app.scheduler.dispatch import Dispatch
from app.scheduler.errors import (
    BrokenInvariant,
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
from app.scheduler.estimates import (
    KEY_CHARS,
    LegKind,
    MapPrior,
    cost_key,
    find_key,
    leg_key,
    way_in_after,
)
from app.scheduler.history import HistoryFilter
from app.scheduler.model import (
    Actor,
    Delivery,
    DeliveryStatus,
    EventKind,
    EventRecord,
    FeedbackKind,
    HoldLimits,
    LibraryEntry,
    ModuleCall,
    NewEvent,
    Order,
    QueueEntry,
)
from app.scheduler.ports import DeliveryQuery, QueueStore, QueueUnit
from app.scheduler.priority import (
    DispatchClass,
    PriorityComponents,
)
from app.scheduler.ranking import Ranking, entry_of, weights_from
from app.scheduler.views import (
    RETRY,
    Assignment,
    CheckEvent,
    DeliveryView,
    Directive,
    DoorBlocked,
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


class QueueService:
    """Submit, steer and dispatch deliveries; see the module docstring for who calls what.

    ``rooms`` are the world's places (valid ``from_room``/``to_room`` and library rooms);
    ``prior`` is what the map says legs cost (optimise mode's estimates start from it).
    """

    def __init__(
        self,
        store: QueueStore,
        clock: Clock,
        settings: PlannerSettings | None = None,
        rooms: Collection[str] = DEFAULT_ROOMS,
        prior: MapPrior | None = None,
    ) -> None:
        self.store = store
        self.prior = prior or MapPrior()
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
            open_by_user = Counter(e.order.user_id for e in entries)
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
                    order=Order(
                        user_id=actor.user_id,
                        command=request.command,
                        from_room=request.from_room,
                        to_room=request.to_room,
                        deadline=request.deadline,
                    ),
                    note=request.note,
                    created_at=now,
                    updated_at=now,
                    status=DeliveryStatus.NEEDS_INPUT if plan is None else DeliveryStatus.QUEUED,
                )
                planned: list[NewEvent] = []
                if plan is not None:  # planned before the insert, so one INSERT carries it
                    planned = delivery.apply_plan(plan, now)
                pending.append((index, actor, request, delivery, planned))
                open_count += 1
                open_by_user[actor.user_id] += 1
            # One insert for the batch; events follow with the ids it assigned, in order.
            added = await unit.add_deliveries([d for _, _, _, d, _ in pending])
            events: list[NewEvent] = []
            for (index, _, _, _, planned), delivery in zip(pending, added, strict=True):
                events.extend(delivery.submitted(now))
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
            pickup = (
                await unit.pickup_times([delivery_id] if delivery.order.from_room else [])
            ).get(delivery_id)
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
                filters.query(
                    user_id=actor.user_id if own else None,
                    status=status,
                    limit=max(1, min(limit, 1000)),
                    offset=max(0, offset),
                )
            )
            pickups = await unit.pickup_times([d.id for d in deliveries if d.order.from_room])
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

        Wait holds the task (:class:`~app.scheduler.model.HoldLimits`): ``hold_timeout_s``
        off the robot when no parcel is carried (a claimed task goes back to the queue and
        its robot is free at once), at most ``wait_active_s`` of the robot's time when its
        parcel is carried, and never past ``wait_max_s`` after the Wait that began the
        hold.  Critical and Minor release a hold and set f of Eq (4).  Raises
        :class:`NotFound`, :class:`InvalidTransition` (finished task) or
        :class:`ValidationFailed` (note too long).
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
            events = delivery.give_feedback(
                kind,
                now,
                note=note,
                actor_id=actor.user_id,
                hold=HoldLimits(
                    queued=timedelta(seconds=self.settings.hold_timeout_s),
                    carried=timedelta(seconds=self.settings.wait_active_s),
                    longest=timedelta(seconds=self.settings.wait_max_s),
                ),
            )
            after_entries = [entry_of(delivery) if e.id == delivery.id else e for e in entries]
            after = self._components_of(after_entries, delivery.id, now, rooms)
            events.append(
                delivery.priority_changed(
                    None if before is None else before.to_json(),
                    None if after is None else after.to_json(),
                    now,
                    f"feedback {kind}",
                )
            )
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
            events = delivery.cancel(now, actor.user_id)
            await unit.save_delivery(delivery)
            await unit.append_events(events)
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
                delivery.order.command,
                0,
                subtasks,
                from_room=delivery.order.from_room,
                to_room=delivery.order.to_room,
            )
            entry = await unit.add_library_version(
                delivery.order.command,
                definition,
                at=now,
                created_by=actor.user_id,
                reason=f"supplied for delivery {delivery_id}",
            )
            events = [entry.stored_event(delivery.id, actor.user_id)]
            await self._plan_waiting(unit, entry, subtasks, now, events, first=delivery)
            await unit.append_events(events)
            ranking = await self._ranking(unit, now)
            refreshed = await unit.get_delivery(delivery_id)
        if refreshed is None:
            raise BrokenInvariant(f"delivery {delivery_id} vanished in its own transaction")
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
            events = [entry.stored_event(None, actor.user_id)]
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
                    entry=e,
                    late=e.late or now > e.order.deadline,
                    dispatch=ranking.dispatch_class(i),
                    priority=ranking.component(i),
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
            held, events = await self._held_after_holds(unit, robot_id, now)
            dispatch = self._dispatch(unit, robot_id, robot_room, now, lease, events)
            current = next((d for d in held if not d.suspended), None)
            if current is not None:
                assignment = dispatch.take(current, "reclaimed")
                dispatch.renew(held)
                await dispatch.save(held)
                if assignment is not None:
                    await unit.append_events(events)
                    return assignment
                held = [d for d in held if not d.status.is_terminal]
            _, assignment = await dispatch.next_work(held, None)
            await unit.append_events(events)
            return assignment

    async def report(
        self,
        robot_id: str,
        delivery_id: int,
        lease_token: int,
        event: CheckEvent,
        *,
        robot: RobotState | None = None,
        snapshot: Mapping[str, Any] | None = None,
    ) -> Directive:
        """Record a check event for the robot's current task and say what to run next.

        * :class:`ModuleSucceeded` — the module must be the one the task is at
          (else :class:`ReportMismatch`: a duplicate); its steps are learned as a
          travel cost; the task advances, records a checkpoint after a subtask, and is
          done after the last one.
        * :class:`ModuleStuck` — the module is retried, and after ``max_attempts``
          stuck reports in one subtask the task fails with the reason.
        * :class:`RoomRecognised`, :class:`DoorChanged` — position and world news.
        * :class:`DoorBlocked` — the robot, carrying nothing, gave up waiting at a closed
          door: the task goes back to the queue (``set_aside``) and is not claimed
          while that door stays closed; the robot gets other work.

        Then Eq (5) is evaluated (switch to a task found where the robot is), a task
        left earlier is resumed when the current one reaches a checkpoint, or the next
        task is claimed when the robot holds nothing.  Raises :class:`LeaseLost`.

        ``robot`` (and its world's ``snapshot``) is the state the robot reports from:
        written in the same transaction, so the world a restarted worker restores and
        what the planner made of the report are never apart; a refused report writes
        neither.
        """
        now = self.clock.now()
        lease = timedelta(seconds=self.settings.lease_s)
        async with self.store.transaction() as unit:
            if robot is not None:
                await unit.save_robot(robot, now, snapshot)
            held, events = await self._held_after_holds(unit, robot_id, now)
            current = self._fenced(held, robot_id, delivery_id, lease_token, now)
            dispatch = self._dispatch(unit, robot_id, event.robot_room, now, lease, events)
            # A report is proof of life: it renews the robot's leases like a heartbeat.
            dispatch.renew(held)
            events.extend(current.mark_late(now))
            checkpoint = current.checkpoint
            if isinstance(event, ModuleSucceeded | ModuleStuck):
                self._check_position(current, event.subtask_index, event.module_index)
            if isinstance(event, ModuleSucceeded):
                events.extend(await self._module_succeeded(unit, current, event, now))
            elif isinstance(event, ModuleStuck):
                events.extend(current.module_stuck(now, event.reason, self.settings.max_attempts))
            elif isinstance(event, DoorChanged):
                events.extend(current.door_changed(event.room, event.open, now))
            elif isinstance(event, DoorBlocked):
                events.extend(current.set_aside(now, robot_id, event.room, event.since))
            elif not isinstance(event, RoomRecognised):
                raise BrokenInvariant(f"no rule for the check event {event!r}")
            finished = (current.id,) if current.status.is_terminal else ()
            current.updated_at = now
            await self._save_all(unit, held)
            set_aside = current.robot_id is None
            if set_aside:  # written first: the claims below must not take it again
                await unit.append_events(events)
                events.clear()
            still_held = [d for d in held if not d.status.is_terminal and d.robot_id is not None]
            active = None if current.status.is_terminal or set_aside else current
            decision, assignment = await dispatch.next_work(
                still_held,
                active,
                at_boundary=current.checkpoint != checkpoint or active is None,
                evaluate=True,
                continue_reason=RETRY if isinstance(event, ModuleStuck) else "continued",
            )
            await unit.append_events(events)
        return Directive(assignment=assignment, decision=decision, finished=finished)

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
            held, events = await self._held_after_holds(unit, robot_id, now)
            current = self._fenced(held, robot_id, delivery_id, lease_token, now)
            events.extend(current.mark_late(now))
            for d in held:
                d.renew(now, lease)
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
            held = await unit.held_by(robot_id)
            current = self._fenced(held, robot_id, delivery_id, lease_token, now)
            events = current.finish(DeliveryStatus.FAILED, now, reason=reason)
            await unit.save_delivery(current)
            rest = [d for d in held if d.id != current.id]
            dispatch = self._dispatch(unit, robot_id, None, now, lease, events)
            decision, assignment = await dispatch.next_work(rest, None, at_boundary=True)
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
                events.extend(d.release(now, robot_id))
            await self._save_all(unit, held)
            await unit.append_events(events)

    # -----------------------------------------------------------------------------------
    # Robots' side internals

    def _dispatch(
        self,
        unit: QueueUnit,
        robot_id: str,
        robot_room: str | None,
        now: datetime,
        lease: timedelta,
        events: list[NewEvent],
    ) -> Dispatch:
        return Dispatch(
            unit, self.settings, self.weights, robot_id, robot_room, now, lease, events, self.prior
        )

    async def _module_succeeded(
        self, unit: QueueUnit, d: Delivery, event: ModuleSucceeded, now: datetime
    ) -> list[NewEvent]:
        """Learn the module's travel cost and advance ``d`` past it."""
        if event.started_in is not None and event.steps >= 0:
            call = d.current_call()
            origin, target = cost_key(call, event.started_in)
            await unit.record_travel(origin, target, float(event.steps))
            for key, steps in await self._legs_learned(unit, d, call, event):
                await unit.record_travel(*key, steps)
        return d.module_done(now, event.steps, event.robot_room, event.started_in)

    @staticmethod
    async def _legs_learned(
        unit: QueueUnit, d: Delivery, call: ModuleCall, event: ModuleSucceeded
    ) -> list[tuple[tuple[str, str], float]]:
        """What a module run teaches the optimiser, by leg kind (see ``estimates``).

        A ``go_to_room`` right after a ``navigate`` of the same subtask completes a leg
        from the room that ``navigate`` left (empty or loaded); a ``find_object`` is
        chained when no module of its subtask ran before it.  Each is learned by room
        and, when the task's events say it, also by the way the robot came into the room
        the leg leaves or the search is in (``kind:A<W``).
        """
        if call.module not in (ModuleName.GO_TO_ROOM, ModuleName.FIND_OBJECT) or d.sequence is None:
            return []
        subtask = d.checkpoint + 1
        before = None
        records = await unit.events_for(d.id, limit=32)
        history = [(r.kind, r.data) for r in records]
        last_done = None
        for index in range(len(records) - 1, -1, -1):
            if records[index].kind == EventKind.MODULE_DONE.value:
                before, last_done = records[index].data, index
                break
        ran_before = (
            before is not None
            and before.get("subtask") == subtask
            and before.get("module_index") == d.module_index - 1
        )
        if call.module == ModuleName.FIND_OBJECT:
            room = event.started_in
            if room is None:
                raise BrokenInvariant(f"delivery {d.id}: find_object done in no known room")
            found = [(find_key(room, chained=not ran_before), float(event.steps))]
            way_in = way_in_after(history)
            by_way = find_key(room, chained=not ran_before, way_in=way_in)
            if way_in is not None and len(by_way[0]) <= KEY_CHARS:
                found.append((by_way, float(event.steps)))
            return found
        came_from = None if before is None else before.get("started_in")
        if not ran_before or before is None or before.get("module") != ModuleName.NAVIGATE:
            return []
        if not isinstance(came_from, str):
            return []
        carrying = lib.load_after(d.sequence, d.checkpoint, d.module_index) > 0
        kind = LegKind.LOADED if carrying else LegKind.EMPTY
        steps = float(before.get("steps", 0)) + float(event.steps)
        legs = [(leg_key(kind, came_from, call.params["room"]), steps)]
        way_in = None if last_done is None else way_in_after(history[:last_done])
        by_way = leg_key(kind, came_from, call.params["room"], way_in)
        if way_in is not None and len(by_way[0]) <= KEY_CHARS:
            legs.append((by_way, steps))
        return legs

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

    @staticmethod
    async def _held_after_holds(
        unit: QueueUnit, robot_id: str, now: datetime
    ) -> tuple[list[Delivery], list[NewEvent]]:
        """The robot's open tasks, after ending every Wait hold past its ``hold_until``
        (the task goes back to queued, or active): one read for both."""
        held, expired = await unit.held_and_expired(robot_id, now)
        events: list[NewEvent] = []
        for d in expired:
            events.extend(d.end_hold(now))
            await unit.save_delivery(d)
        return held, events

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
            DeliveryQuery(status=DeliveryStatus.NEEDS_INPUT, command=entry.command, limit=10_000)
        )
        if first is not None and all(d.id != first.id for d in waiting):
            waiting.append(first)
        for d in waiting:
            try:
                plan = lib.expand(
                    entry.command,
                    entry.version,
                    subtasks,
                    from_room=d.order.from_room,
                    to_room=d.order.to_room,
                )
            except ValidationFailed:
                continue  # this one needs a departure room the definition cannot fill
            events.extend(d.apply_plan(plan, now))
            await unit.save_delivery(d)

    async def _visible(
        self, unit: QueueUnit, actor: Actor, delivery_id: int, *, for_update: bool = False
    ) -> Delivery:
        delivery = await unit.get_delivery(delivery_id, for_update=for_update)
        if delivery is None or not actor.may_act_on(delivery.order.user_id):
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
            delivery=replace(d),
            late=d.late or (not d.status.is_terminal and now > d.order.deadline),
            sequence=self._sequence_view(d),
            priority=None if ranked is None else ranked[1],
            position=None if ranked is None else ranked[0],
            dispatch=None if ranked is None else ranked[2],
            events=tuple(events),
            eta_pickup_at=None if d.status.is_terminal else d.eta_pickup_at,
            eta_delivered_at=None if d.status.is_terminal else d.eta_delivered_at,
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
