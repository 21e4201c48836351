"""The dispatch decision: which module a robot runs next, inside one unit of work.

A :class:`Dispatch` is made for one robot at one instant (a claim, a report, a
failure).  It decides, in this order (the rules of ``QueueService.report``):

1. a current task that Wait holds pauses where it is: nothing else is decided;
2. Eq (5) at a check event: switch to a task found where the robot is (``evaluate``);
3. at a boundary with nothing current, Eq (5)'s natural next (a task starting here);
4. at a boundary, resume a suspended task (unless the current one's next subtask is
   where the robot is, or a ready Critical task waits);
5. continue the current task (skipping moves to the room the robot is in);
6. claim the best ready task that fits the gripper, in Eq (3)-(4) order.

The open queue is ranked once for the decision; it is ranked again only when a task
the decision saved changed the fields ranking reads (e.g. it finished on the spot).
Every delivery the decision changes is saved; its events are appended to ``events``.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timedelta
from typing import Any

from app.core.config import PlannerMode, PlannerSettings
from app.core.modules import ModuleName
from app.scheduler import library as lib
from app.scheduler.adjustment import (
    Candidate,
    HeldTask,
    SwitchDecision,
    SwitchReason,
    decide_next,
    decide_switch,
    pick_resume,
    robot_load,
)
from app.scheduler.at_risk import needs_history, risk_events, was_at_risk
from app.scheduler.errors import BrokenInvariant
from app.scheduler.estimates import CORRIDOR, LegKind, MapPrior, TravelCosts, way_in_after
from app.scheduler.model import (
    Delivery,
    DeliveryStatus,
    EventKind,
    FeedbackKind,
    NewEvent,
    QueueEntry,
    decision_event,
    unplanned,
)
from app.scheduler.ports import QueueUnit
from app.scheduler.priority import PriorityWeights
from app.scheduler.ranking import Positions, Ranking, entry_of
from app.scheduler.sequencing import (
    EXACT_LIMIT,
    HORIZON,
    Eq34,
    OpenTask,
    SequencePlan,
    gains_over,
    greedy_order,
    plan_of_order,
    plan_sequence,
)
from app.scheduler.sharing import idle_rooms, left_for_chains, left_to_others
from app.scheduler.views import Assignment

LOOKAHEAD = max(EXACT_LIMIT, HORIZON) + 1
"""Optimise mode: at most this many tasks (the robot's and the top ready ones) are planned;
one more than the exact limit, so a longer queue is planned with the horizon."""

WAY_IN_EVENTS = 32
"""How many of a task's latest events are read for the way the robot came into a room
(a delivery's claim and its modules fit; the way in is unknown if its claim is older)."""


def held_task(d: Delivery, *, current: bool) -> HeldTask:
    """The adjustment's view of a task the robot holds (or considers)."""
    if d.sequence is None:
        raise unplanned(d)
    return HeldTask(
        id=d.id,
        deadline=d.order.deadline,
        plan=d.sequence,
        checkpoint=d.checkpoint,
        module_index=d.module_index,
        current=current,
        critical=d.feedback is FeedbackKind.CRITICAL,
    )


def candidates(found: Sequence[Delivery], priorities: Mapping[int, float]) -> list[Candidate]:
    """Planned tasks found where the robot is, with their P'."""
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


def assignment_of(d: Delivery, reason: str) -> Assignment:
    """The assignment for the module ``d`` is at (it must be held by a robot)."""
    if d.sequence is None:
        raise unplanned(d)
    if d.robot_id is None or d.lease_expires_at is None:
        raise BrokenInvariant(f"delivery {d.id} is assigned without a robot's lease")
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
        from_room=d.order.from_room,
        to_room=d.order.to_room,
        deadline=d.order.deadline,
    )


@dataclass(slots=True)
class Dispatch:
    """One robot's dispatch decision in one unit of work (see the module docstring)."""

    unit: QueueUnit
    settings: PlannerSettings
    weights: PriorityWeights
    robot_id: str
    robot_room: str | None
    now: datetime
    lease: timedelta
    events: list[NewEvent]
    prior: MapPrior = field(default_factory=MapPrior)
    _ranking: Ranking | None = None
    _positions: Positions | None = None
    _ranked: dict[int, QueueEntry] | None = None
    _shared: bool | None = None
    _left: dict[int, str] | None = None
    _way_in: tuple[str | None] | None = None

    # -----------------------------------------------------------------------------------
    # The ranking, computed once

    async def ranking(self) -> Ranking:
        """The open queue ranked for this robot (its own room only)."""
        if self._ranking is None:
            rooms = {self.robot_room} if self.robot_room else set()
            self._ranking = Ranking.compute(
                await self.unit.open_entries(), self.now, rooms, self.weights
            )
            self._positions = None
            self._ranked = {e.id: e for e in self._ranking.entries}
        return self._ranking

    async def positions(self) -> Positions:
        """Delivery id → (position, components, class) of :meth:`ranking`."""
        ranking = await self.ranking()
        if self._positions is None:
            self._positions = ranking.positions()
        return self._positions

    async def save(self, deliveries: Sequence[Delivery]) -> None:
        """Save, and forget the ranking if a saved task changed what it was ranked by."""
        for d in deliveries:
            await self.unit.save_delivery(d)
            if self._ranked is None:
                continue
            ranked = self._ranked.get(d.id)
            now_open = not d.status.is_terminal
            if (ranked is None and now_open) or (
                ranked is not None and (not now_open or ranked != entry_of(d))
            ):
                self._ranking = self._positions = self._ranked = None

    # -----------------------------------------------------------------------------------
    # The decision

    async def next_work(
        self,
        held: list[Delivery],
        current: Delivery | None,
        *,
        at_boundary: bool = True,
        evaluate: bool = False,
        continue_reason: str = "continued",
    ) -> tuple[SwitchDecision | None, Assignment | None]:
        """Decide the robot's next module: switch (Eq 5), resume, continue or claim.

        ``held`` are the robot's open tasks (``current`` among them unless None).
        """
        decision: SwitchDecision | None = None
        if current is not None and current.status is DeliveryStatus.WAITING:
            # A held task pauses where it is; nothing else is decided until it resumes.
            return None, assignment_of(current, "continued")
        if self.settings.mode is PlannerMode.OPTIMISE:
            return await self._optimised(held, current, continue_reason)
        if evaluate and current is not None:
            decision = await self._evaluate_switch(held)
            if decision.switch and decision.to_task is not None:
                target = await self.unit.claim_candidate(decision.to_task, self.now)
                if target is not None:
                    why = decision.to_json()
                    await self.leave(current)
                    self.events.append(
                        decision_event(
                            EventKind.SWITCHED_OUT, current.id, why, self.now, self.robot_id
                        )
                    )
                    self.events.append(
                        decision_event(
                            EventKind.SWITCHED_IN, target.id, why, self.now, self.robot_id
                        )
                    )
                    assignment = self.take(target, "switched")
                    self.renew(held)
                    await self.save([*held, target])
                    return decision, assignment
            elif decision.declined:
                self.events.append(
                    decision_event(
                        EventKind.SWITCH_DECLINED,
                        current.id,
                        decision.to_json(),
                        self.now,
                        self.robot_id,
                    )
                )
        if evaluate and current is None and self.settings.adjustment:
            # A boundary (the robot finished here): Eq (5)'s natural next.  A bare claim
            # keeps Eq (3)-(4)'s order.
            chained = await self._natural_next(held)
            if chained is not None:
                if chained[1] is not None:
                    return chained
                decision = chained[0]
        # A suspended task that Wait holds stays where it is until its hold ends.
        suspended = self._suspended(held, current)
        room = self.robot_room
        if current is not None and room is not None and current.next_room == room:
            # Work here first: the current task is not left where its next subtask is.
            suspended = []
        if at_boundary and suspended:
            choice = await self._resume_choice(held, current)
            if choice is not None:
                resumed = next(d for d in suspended if d.id == choice.id)
                if current is not None:
                    await self.leave(current)
                self.events.extend(
                    resumed.resume(self.now, self.robot_id, None if current is None else current.id)
                )
                assignment = self.take(resumed, "resumed")
                self.renew(held)
                await self.save(held)
                if assignment is None:
                    rest = _still_held(held, self.robot_id)
                    current_rest = next((d for d in rest if not d.suspended), None)
                    return await self.next_work(rest, current_rest)
                return decision, assignment
        if current is not None:
            assignment = self.enter(current, continue_reason)
            await self.save([current])
            if assignment is None:
                # Skipping modules finished the task (the robot already was there).
                return await self.next_work([d for d in held if d is not current], None)
            return decision, assignment
        return decision, await self.claim_fresh(held)

    def take(self, d: Delivery, reason: str) -> Assignment | None:
        """Make ``d`` the robot's current task under a new fencing token, and enter it."""
        self.events.extend(d.take(self.robot_id, self.now, self.lease))
        return self.enter(d, reason)

    def enter(self, d: Delivery, reason: str) -> Assignment | None:
        """The assignment for ``d``'s next module, skipping what the robot need not do.

        None when skipping finished the whole task (``d`` is done).
        """
        self.events.extend(d.enter(self.robot_room, self.now))
        if d.status.is_terminal:
            return None
        return assignment_of(d, reason)

    async def shared(self) -> bool:
        """Whether other robots work from this queue (the office has several robots)."""
        if self._shared is None:
            self._shared = len(await self.unit.robot_rooms()) > 1
        return self._shared

    async def leave(self, d: Delivery) -> None:
        """The robot leaves its current task ``d`` for another one.

        Alone, it keeps ``d`` suspended and resumes it later.  With other robots, a task
        whose parcel is not aboard goes back to the queue (``released``): kept suspended,
        it would wait for this robot while another one stands idle.
        """
        if await self.shared() and not d.carrying():
            self.events.extend(d.release(self.now, self.robot_id))
        else:
            d.suspend(self.now)

    async def left_to_others(self) -> Mapping[int, str]:
        """The ready tasks this robot leaves to an idle robot clearly nearer their pick-up
        and, in optimise mode, to a busy robot whose delivery ends in their pick-up room,
        id → that robot (:mod:`app.scheduler.sharing`); none when it works alone."""
        if self._left is None:
            self._left = {}
            if await self.shared():
                ranking = await self.ranking()
                busy = [
                    e.robot_id
                    for e in ranking.entries
                    if e.robot_id is not None
                    and e.lease_expires_at is not None
                    and e.lease_expires_at > self.now
                ]
                idle = idle_rooms(await self.unit.robots_seen(), self.robot_id, busy, self.now)
                if idle:
                    costs = TravelCosts(await self.unit.travel_costs(), self.prior)
                    pickups = {e.id: e.order.from_room for e in ranking.entries}
                    self._left = left_to_others(
                        [(i, pickups[i]) for i in ranking.ready()],
                        self.robot_room,
                        idle,
                        lambda room, pickup: (
                            0.0 if room == pickup else costs.leg(LegKind.EMPTY, room, pickup)
                        ),
                    )
                if self.settings.mode is PlannerMode.OPTIMISE:
                    # the optimiser plans by travel costs; paper mode keeps Eq (3)-(4)'s order
                    self._left.update(self._left_for_chains(ranking, self._left))
        return self._left

    def _left_for_chains(self, ranking: Ranking, left: Mapping[int, str]) -> dict[int, str]:
        """The ready tasks left to busy robots whose current task ends in their pick-up
        room (:func:`~app.scheduler.sharing.left_for_chains`), of those not left yet."""
        ends: dict[str, tuple[datetime, str]] = {}
        far = datetime.min.replace(tzinfo=self.now.tzinfo)
        for e in ranking.entries:
            if (
                e.robot_id is None
                or e.robot_id == self.robot_id
                or e.status is not DeliveryStatus.ACTIVE
                or e.lease_expires_at is None
                or e.lease_expires_at <= self.now
            ):
                continue
            # a robot's work ends where its last planned delivery is made
            at = e.eta_delivered_at or far
            if e.robot_id not in ends or at >= ends[e.robot_id][0]:
                ends[e.robot_id] = (at, e.order.to_room)
        if not ends:
            return {}
        pickups = {e.id: e.order.from_room for e in ranking.entries}
        return left_for_chains(
            [(i, pickups[i]) for i in ranking.ready() if i not in left],
            self.robot_room,
            {robot: ends[robot][1] for robot in sorted(ends)},
        )

    async def _here_first(self, held: Sequence[Delivery], current: Delivery | None) -> set[int]:
        """With other robots, a fresh claim in a room with ready tasks there: those tasks
        and any Eq (3)-(4) ranks above them (Eq 4's location term already favours them,
        so only urgent work does); empty otherwise (no restriction).  The robot chains as
        a robot alone does; the rest of a longer plan would be other robots' work anyway."""
        room = self.robot_room
        if (
            current is not None
            or self._suspended(held, current)
            or room is None
            or room == CORRIDOR
            or not await self.shared()
        ):
            return set()
        ranking = await self.ranking()
        left = await self.left_to_others()  # only optimise mode asks (_plans)
        pickups = {e.id: e.order.from_room for e in ranking.entries}
        ready = [i for i in ranking.ready() if i not in left]
        if not any(pickups[i] == room for i in ready):
            return set()
        chosen: set[int] = set()
        seen_here = False
        for i in ready:
            here = pickups[i] == room
            if here or not seen_here:
                chosen.add(i)
            seen_here = seen_here or here
        return chosen

    async def way_in(self, current: Delivery | None = None) -> str | None:
        """The way the robot came into the room it is in (the room its last leg left, or
        the corridor), from the events of the task it last worked on; None when unknown.

        That task is the one of the robot's latest ``module_done`` in this decision's
        events (the report being decided on), else ``current``.
        """
        if self._way_in is None:
            self._way_in = (await self._find_way_in(current),)
        return self._way_in[0]

    async def _find_way_in(self, current: Delivery | None) -> str | None:
        room = self.robot_room
        if room is None or room == CORRIDOR:
            return None
        delivery_id = None if current is None else current.id
        for e in reversed(self.events):
            if e.kind is EventKind.MODULE_DONE and e.robot_id == self.robot_id:
                delivery_id = e.delivery_id
                break
        if delivery_id is None:
            return None
        stored = await self.unit.events_for(delivery_id, limit=WAY_IN_EVENTS)
        history: list[tuple[str, Mapping[str, Any]]] = [(r.kind, r.data) for r in stored]
        history += [(e.kind.value, e.data) for e in self.events if e.delivery_id == delivery_id]
        last_room = None
        for kind, data in history:
            if kind in (EventKind.MODULE_DONE.value, EventKind.CLAIMED.value):
                last_room = data.get("robot_room")
        if last_room != room:
            return None  # the robot has moved since: where from is not known here
        return way_in_after(history)

    def renew(self, held: Sequence[Delivery]) -> None:
        """Renew the lease of every open task the robot holds."""
        for d in held:
            d.renew(self.now, self.lease)

    async def claim_fresh(
        self,
        held: list[Delivery],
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
        ranking = await self.ranking()
        positions = await self.positions()
        load = robot_load([held_task(d, current=False) for d in held])
        left = await self.left_to_others()
        for delivery_id in ranking.ready():
            if (only is not None and delivery_id not in only) or delivery_id in left:
                continue
            candidate = await self.unit.claim_candidate(delivery_id, self.now)
            if candidate is None or candidate.sequence is None:
                continue
            previous = candidate.robot_id
            taken_over = previous is not None and previous != self.robot_id
            takeover_event = candidate.take_over(self.robot_id, self.now) if taken_over else None
            subtask = lib.next_subtask(candidate.sequence, candidate.checkpoint)
            if subtask is None or not lib.fits_gripper(
                subtask, load, self.settings.gripper_capacity
            ):
                continue
            if takeover_event is not None:
                self.events.append(takeover_event)
            position, components, _ = positions[candidate.id]
            candidate.priority = components.total
            candidate.suspended = False
            if before is not None:
                self.events.append(before)
            claimed = candidate.claimed(
                self.robot_id, self.robot_room, position, components.to_json(), self.now
            )
            # the way the robot came into its room: a chained task's first costs depend on it
            way_in = await self.way_in()
            if way_in is not None:
                claimed = replace(claimed, data={**claimed.data, "way_in": way_in})
            self.events.append(claimed)
            why = "taken_over" if taken_over else reason
            assignment = self.take(candidate, why)
            await self.save([candidate])
            if assignment is not None:
                return assignment
        return None

    # -----------------------------------------------------------------------------------
    # Eq (5) and resuming

    @staticmethod
    def _suspended(held: Sequence[Delivery], current: Delivery | None) -> list[Delivery]:
        return [
            d
            for d in held
            if d.suspended and d is not current and d.status is DeliveryStatus.ACTIVE
        ]

    async def _priorities(self, found: Sequence[Delivery]) -> dict[int, float]:
        """P' of the ``found`` tasks that are open (the others count 0)."""
        positions = await self.positions()
        return {d.id: positions[d.id][1].total for d in found if d.id in positions}

    async def _evaluate_switch(self, held: list[Delivery]) -> SwitchDecision:
        room = self.robot_room
        found = [] if room is None else await self.unit.queued_at(room)
        priorities = await self._priorities(found) if found else {}
        costs = TravelCosts(await self.unit.travel_costs()) if found else TravelCosts()
        return decide_switch(
            robot_room=room,
            held=[held_task(d, current=not d.suspended) for d in held],
            candidates=candidates(found, priorities),
            now=self.now,
            costs=costs,
            step_s=self.settings.step_s,
            threshold_s=self.settings.slack_threshold_s,
            capacity=self.settings.gripper_capacity,
            enabled=self.settings.adjustment,
        )

    async def _resume_choice(
        self, held: list[Delivery], current: Delivery | None
    ) -> HeldTask | None:
        """The suspended task to resume now, if any (None: claim or continue instead).

        The highest-P' suspended task that fits the gripper, unless a ready Critical task
        is waiting and the suspended one is not: Critical beats everything.
        """
        suspended = self._suspended(held, current)
        if not suspended:
            return None
        load = robot_load([held_task(d, current=d is current) for d in held])
        choice = pick_resume(
            [held_task(d, current=False) for d in suspended],
            {d.id: d.priority for d in suspended},
            load,
            self.settings.gripper_capacity,
        )
        if choice is None or choice.critical:
            return choice
        ranking = await self.ranking()
        for delivery_id in ranking.ready():
            _, components, _ = (await self.positions())[delivery_id]
            if components.feedback > 0:
                return None  # a Critical task waits in the queue: claim it first
            break
        return choice

    async def _next_up(self, held: list[Delivery]) -> HeldTask | None:
        """What Eq (3)-(4) would run next with no current task: resume, else claim."""
        resume = await self._resume_choice(held, None)
        if resume is not None:
            return resume
        load = robot_load([held_task(d, current=False) for d in held])
        for delivery_id in (await self.ranking()).ready():
            d = await self.unit.get_delivery(delivery_id)
            if d is None or d.sequence is None:
                continue
            subtask = lib.next_subtask(d.sequence, d.checkpoint)
            if subtask is not None and lib.fits_gripper(
                subtask, load, self.settings.gripper_capacity
            ):
                return held_task(d, current=False)
        return None

    async def _natural_next(
        self, held: list[Delivery]
    ) -> tuple[SwitchDecision, Assignment | None] | None:
        """Eq (5) at a boundary: claim a task that starts where the robot is, or not.

        None when there is no candidate in the robot's room (nothing to decide);
        otherwise the decision and, when it switched, the chained task's assignment.
        """
        room = self.robot_room
        found = [] if room is None else await self.unit.queued_at(room)
        if not found:
            return None
        priorities = await self._priorities(found)
        next_up = await self._next_up(held)
        decision = decide_next(
            robot_room=room,
            held=[held_task(d, current=False) for d in held],
            next_up=next_up,
            candidates=candidates(found, priorities),
            now=self.now,
            costs=TravelCosts(await self.unit.travel_costs()),
            step_s=self.settings.step_s,
            threshold_s=self.settings.slack_threshold_s,
            capacity=self.settings.gripper_capacity,
            enabled=self.settings.adjustment,
        )
        why = decision.to_json()
        if decision.switch and decision.to_task is not None:
            switched_in = decision_event(
                EventKind.SWITCHED_IN, decision.to_task, why, self.now, self.robot_id
            )
            assignment = await self.claim_fresh(
                held, only=(decision.to_task,), reason="chained", before=switched_in
            )
            if assignment is not None:
                return decision, assignment
        for task, _ in decision.declined:
            self.events.append(
                decision_event(EventKind.SWITCH_DECLINED, task, why, self.now, self.robot_id)
            )
        return decision, None

    # -----------------------------------------------------------------------------------
    # Optimise mode: the optimiser's order, adopted when it gains more than the margin

    def _open_task(
        self,
        d: Delivery,
        rank: int,
        *,
        current: bool,
        submitted: int = 0,
    ) -> OpenTask:
        if d.sequence is None:
            raise unplanned(d)
        return OpenTask(
            id=d.id,
            plan=d.sequence,
            checkpoint=d.checkpoint,
            module_index=d.module_index if current else 0,
            deadline_steps=(d.order.deadline - self.now).total_seconds() / self.settings.step_s,
            rank=rank,
            critical=d.feedback is FeedbackKind.CRITICAL,
            minor=d.feedback is FeedbackKind.MINOR,
            current=current,
            from_room=d.order.from_room,
            submitted=submitted,
        )

    async def _plans(
        self, held: list[Delivery], current: Delivery | None
    ) -> tuple[SequencePlan, SequencePlan, dict[int, Delivery]] | None:
        """The optimiser's plan and going on with the robot's own, over the same tasks."""
        ranking = await self.ranking()
        positions = await self.positions()
        mine = [d for d in self._suspended(held, current) if d.sequence is not None]
        if current is not None:
            mine.insert(0, current)
        known = {d.id: d for d in mine}
        others = await self.left_to_others()
        here = await self._here_first(held, current)
        for delivery_id in ranking.ready():
            if len(known) >= LOOKAHEAD:
                break
            if delivery_id in known or delivery_id in others:
                continue
            if here and delivery_id not in here:
                continue
            d = await self.unit.get_delivery(delivery_id)
            if d is not None and d.sequence is not None:
                known[d.id] = d
        if not known:
            return None
        last = len(positions) + 1
        tasks = []
        for d in known.values():
            placed = positions.get(d.id)
            rank, submitted = (last, last) if placed is None else (placed[0], placed[1].order_rank)
            tasks.append(self._open_task(d, rank, current=d is current, submitted=submitted))
        place = self.robot_room
        way_in = await self.way_in(current)
        left = None if current is None else await self._left_room(current)
        if left is not None and current is not None:
            # On a leg in the corridor: every task is estimated from the room the robot
            # left, the current one as if its leg had not begun (the way out is spent
            # whatever comes next), not from "the corridor" as if from the start.
            place, navigated = left
            way_in = None  # the way into the room it left is not looked up
            if navigated:
                tasks = [
                    replace(t, module_index=t.module_index - 1) if t.id == current.id else t
                    for t in tasks
                ]
        costs = TravelCosts(await self.unit.travel_costs(), self.prior)
        plan = plan_sequence(tasks, place, costs, way_in=way_in)
        # Going on: the current task first, then the order of the robot's last plan (its
        # estimates say when each is delivered), new tasks after in Eq (3)-(4) order —
        # with the hard rules (parcel aboard, Critical, Minor) applied.
        far = datetime.max.replace(tzinfo=self.now.tzinfo)
        going = sorted(
            (t for t in tasks if not t.held),
            key=lambda t: (
                t.tier,
                not t.current,
                known[t.id].eta_delivered_at or far,
                t.rank,
            ),
        )
        going_on = plan_of_order(tasks, [t.id for t in going], place, costs, way_in)
        if current is None:
            own = any(d.eta_delivered_at is not None for d in known.values())
            going_on = self._fresh_reference(
                tasks, place, costs, way_in, plan, going_on if own else None
            )
        return plan, going_on, known

    def _fresh_reference(
        self,
        tasks: list[OpenTask],
        place: str | None,
        costs: TravelCosts,
        way_in: str | None,
        plan: SequencePlan,
        going_on: SequencePlan | None,
    ) -> SequencePlan:
        """What a fresh claim goes on with unless the plan gains more than the margin.

        Nothing is begun, so besides the robot's own plan there are two more cautious
        orders: what no adjustment would do from here (its greedy re-rank by Eq 3-4, the
        robot where each task ends), and the best order by the legs' room-only estimates
        (a way in is learned from few runs).  The first of the robot's own plan, no
        adjustment's and the room-only order that the plan does not beat by the margin
        (all priced the same way) is kept; if the plan beats all three, the cheapest.
        ``going_on`` is None when the robot has no plan of its own yet (no task has an
        expected delivery time): the Eq (3)-(4) order of the moment is not one.
        """
        w = self.weights
        margin = self.settings.switch_margin_steps

        def greedy() -> SequencePlan:
            order = greedy_order(tasks, place, costs, Eq34(w.alpha, w.beta, w.lam), way_in)
            return plan_of_order(tasks, order, place, costs, way_in)

        def by_room() -> SequencePlan | None:
            room_only = costs.room_only()
            if room_only is None:
                return None  # no way in is learned: the plan's own order
            order = plan_sequence(tasks, place, room_only).order
            return plan_of_order(tasks, order, place, costs, way_in)

        def own() -> SequencePlan | None:
            return going_on

        # each is built only when the ones before it were beaten by the margin
        tried: list[SequencePlan] = []
        makers: tuple[Callable[[], SequencePlan | None], ...] = (own, greedy, by_room)
        for make in makers:
            candidate = make()
            if candidate is None:
                continue
            if not gains_over(plan.objective, candidate.objective, margin):
                return candidate
            tried.append(candidate)
        return min(tried, key=lambda c: c.objective.key())

    async def _left_room(self, current: Delivery) -> tuple[str, bool] | None:
        """The room the robot left for the current task's leg, while it is in the corridor
        on that leg (its ``navigate`` running, or done with the ``go_to_room`` next); and
        whether that ``navigate`` is done.  None otherwise."""
        if self.robot_room != CORRIDOR or current.sequence is None:
            return None
        modules = current.sequence.subtasks[current.checkpoint + 1].modules
        i = current.module_index
        running = (
            modules[i].module == ModuleName.NAVIGATE
            and i + 1 < len(modules)
            and modules[i + 1].module == ModuleName.GO_TO_ROOM
        )
        done = (
            i >= 1
            and modules[i].module == ModuleName.GO_TO_ROOM
            and modules[i - 1].module == ModuleName.NAVIGATE
        )
        if not (running or done):
            return None
        stored = await self.unit.events_for(current.id, limit=8)
        history: list[tuple[str, Mapping[str, Any]]] = [(r.kind, r.data) for r in stored]
        history += [(e.kind.value, e.data) for e in self.events if e.delivery_id == current.id]
        for kind, data in reversed(history):
            if kind == EventKind.MODULE_DONE.value:
                if done:
                    ok = (
                        data.get("module") == ModuleName.NAVIGATE
                        and data.get("module_index") == i - 1
                    )
                    room = data.get("started_in") if ok else None
                else:
                    room = data.get("robot_room")
            elif kind in (EventKind.CLAIMED.value, EventKind.MODULES_SKIPPED.value):
                room = None if done else data.get("robot_room")
            elif kind in (EventKind.RESUMED.value, EventKind.TAKEN_OVER.value):
                return None  # where the robot was then is not known here
            else:
                continue
            if isinstance(room, str) and room != CORRIDOR:
                return room, done
            return None
        return None

    async def _optimised(
        self, held: list[Delivery], current: Delivery | None, continue_reason: str
    ) -> tuple[SwitchDecision | None, Assignment | None]:
        """Optimise mode's decision: go on with the robot's plan, or adopt a better one."""
        plans = await self._plans(held, current)
        if plans is None:
            return None, None
        plan, going_on, known = plans
        margin = self.settings.switch_margin_steps
        adopt = gains_over(plan.objective, going_on.objective, margin)
        chosen = plan if adopt else going_on
        if not chosen.tasks:
            return None, None
        first = known[chosen.tasks[0].id]
        switch = first is not current
        decision = SwitchDecision(
            switch=switch,
            reason=SwitchReason.PLANNED if switch else SwitchReason.GOING_ON,
            message=(
                f"plan {plan.objective.to_json()} against going on "
                f"{going_on.objective.to_json()} (margin {margin:g} steps)"
            ),
            robot_room=self.robot_room,
            threshold_s=margin * self.settings.step_s,
            from_task=None if current is None else current.id,
            to_task=first.id,
        )
        why = {**decision.to_json(), "plan": plan.to_json(), "going_on": going_on.to_json()}
        await self._record_etas(chosen, known)
        if not switch:
            if current is None:
                raise BrokenInvariant(f"robot {self.robot_id}: kept a task it does not hold")
            assignment = self.enter(current, continue_reason)
            await self.save([current])
            if assignment is None:  # skipping finished it (the robot already was there)
                return await self.next_work([d for d in held if d is not current], None)
            return decision, assignment
        # Resume only what this robot holds; a suspended delivery another robot left behind
        # (its lease ran out) is claimed like any other, so the claim is stored.
        if first.suspended and any(d is first for d in held):
            if current is not None:
                await self.leave(current)
                self.events.append(
                    decision_event(EventKind.SWITCHED_OUT, current.id, why, self.now, self.robot_id)
                )
            self.events.extend(
                first.resume(self.now, self.robot_id, None if current is None else current.id)
            )
            assignment = self.take(first, "resumed")
            self.renew(held)
            await self.save(held)
            if assignment is None:
                rest = _still_held(held, self.robot_id)
                return await self.next_work(rest, next((d for d in rest if not d.suspended), None))
            return decision if current is not None else None, assignment
        switched_in = decision_event(EventKind.SWITCHED_IN, first.id, why, self.now, self.robot_id)
        claimed = await self.claim_fresh(
            held,
            only=(first.id,),
            reason="planned" if current is not None else "claimed",
            before=switched_in if current is not None else None,
        )
        if claimed is None:
            # taken by another robot meanwhile: go on, or the next best claim
            if current is not None:
                assignment = self.enter(current, continue_reason)
                await self.save([current])
                return None, assignment
            return None, await self.claim_fresh(held)
        if current is not None:
            await self.leave(current)
            self.events.append(
                decision_event(EventKind.SWITCHED_OUT, current.id, why, self.now, self.robot_id)
            )
            self.renew(held)
            await self.save(held)
            return decision, claimed
        return None, claimed

    async def _record_etas(self, plan: SequencePlan, known: dict[int, Delivery]) -> None:
        """Store when the plan expects each task picked up and delivered (and tell of a
        delivery it puts past its deadline: :mod:`app.scheduler.at_risk`)."""
        step = timedelta(seconds=self.settings.step_s)
        etas = {
            t.id: (
                None if t.pickup_steps is None else self.now + step * t.pickup_steps,
                None if t.finish_steps is None else self.now + step * t.finish_steps,
            )
            for t in plan.tasks
        }
        arrivals = {i: delivered for i, (_pickup, delivered) in etas.items()}
        history = {
            i: was_at_risk(await self.unit.events_for(i, limit=200))
            for i in needs_history(known, arrivals, self.now)
        }
        self.events.extend(risk_events(known, arrivals, self.now, self.robot_id, history))
        await self.unit.record_etas(etas)


def _still_held(held: Sequence[Delivery], robot_id: str) -> list[Delivery]:
    """The open tasks of ``held`` the robot still holds (none it gave back)."""
    return [d for d in held if not d.status.is_terminal and d.robot_id == robot_id]


__all__ = ["Dispatch", "assignment_of", "candidates", "held_task"]
