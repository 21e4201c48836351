"""Queue invariants under random use: submit, feedback, cancel, claim, report, restart.

Checked after every step: no task is lost, a robot runs at most one task and a task is
run by at most one robot (stale workers are fenced), terminal states never change, a
delivery is done at most once — and a robot that holds nothing claims the top of the
computed dispatch order among the ready tasks.
"""

from __future__ import annotations

import asyncio
import contextlib
from datetime import timedelta
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from app.core.clock import ManualClock
from app.core.config import PlannerMode
from app.scheduler.errors import DomainError, LeaseLost
from app.scheduler.fake import InMemoryQueueStore
from app.scheduler.model import DeliveryStatus, FeedbackKind
from app.scheduler.ports import DeliveryQuery
from app.scheduler.service import QueueService, Ranking
from app.scheduler.views import Assignment, RoomRecognised
from tests.unit.scheduler.support import (
    MEMBER_A,
    MEMBER_B,
    default_library,
    make_service,
    succeeded,
    where_after,
)

ROOMS = ["room1", "room2", "room3", "room4"]
ROBOTS = ["r1", "r2"]


class QueueMachine(RuleBasedStateMachine):
    mode = PlannerMode.PAPER
    """Paper mode claims by Eq (3)-(4) and gives a robot its own tasks back first."""

    def __init__(self) -> None:
        super().__init__()
        self.loop = asyncio.new_event_loop()
        self.clock = ManualClock()
        self.store = InMemoryQueueStore(default_library(), seeded_at=self.clock.now())
        self.service = self._new_service()
        self.submitted: list[int] = []
        self.terminal: dict[int, DeliveryStatus] = {}
        self.assignment: dict[str, Assignment | None] = dict.fromkeys(ROBOTS)
        self.room: dict[str, str] = dict.fromkeys(ROBOTS, "corridor")
        # the assignment a robot's previous process held when it was restarted
        self.zombie: dict[str, Assignment | None] = dict.fromkeys(ROBOTS)

    def _new_service(self) -> QueueService:
        return make_service(self.store, self.clock, lease_s=20, hold_timeout_s=30, mode=self.mode)

    def run(self, coro: Any) -> Any:
        return self.loop.run_until_complete(coro)

    def teardown(self) -> None:
        self.loop.close()

    def _deliveries(self) -> dict[int, Any]:
        async def load() -> dict[int, Any]:
            async with self.store.snapshot() as unit:
                return {d.id: d for d in await unit.list_deliveries(DeliveryQuery(limit=10_000))}

        result: dict[int, Any] = self.run(load())
        return result

    def _valid(self, robot: str, a: Assignment) -> bool:
        d = self._deliveries()[a.delivery_id]
        return (
            d.robot_id == robot
            and d.lease_token == a.lease_token
            and not d.status.is_terminal
            and not d.suspended
            and d.lease_expires_at is not None
            and d.lease_expires_at > self.clock.now()
        )

    # ------------------------------------------------------------------ rules

    @rule(
        user=st.sampled_from([MEMBER_A, MEMBER_B]),
        rooms=st.lists(st.sampled_from(ROOMS), min_size=2, max_size=2, unique=True),
        due=st.integers(5, 600),
    )
    def submit(self, user: Any, rooms: list[str], due: int) -> None:
        view = self.run(
            self.service.submit(
                user,
                from_room=rooms[0],
                to_room=rooms[1],
                deadline=self.clock.now() + timedelta(seconds=due),
            )
        )
        self.submitted.append(view.id)

    @precondition(lambda self: self.submitted)
    @rule(data=st.data(), kind=st.sampled_from(list(FeedbackKind)))
    def feedback(self, data: st.DataObject, kind: FeedbackKind) -> None:
        target = data.draw(st.sampled_from(self.submitted))
        self._try(self.service.feedback(self._owner(target), target, kind))

    @precondition(lambda self: self.submitted)
    @rule(data=st.data())
    def cancel(self, data: st.DataObject) -> None:
        target = data.draw(st.sampled_from(self.submitted))
        self._try(self.service.cancel(self._owner(target), target))

    @rule(robot=st.sampled_from(ROBOTS))
    def claim(self, robot: str) -> None:
        deliveries = self._deliveries()
        holds = [d for d in deliveries.values() if d.robot_id == robot and not d.status.is_terminal]
        expected: int | None = None
        if not holds:

            async def ready() -> list[int]:
                async with self.store.snapshot() as unit:
                    entries = await unit.open_entries()
                ranking = Ranking.compute(
                    entries, self.clock.now(), {self.room[robot]}, self.service.weights
                )
                return ranking.ready()

            order: list[int] = self.run(ready())
            expected = order[0] if order else None
        a = self.run(self.service.claim(robot, self.room[robot]))
        self.assignment[robot] = a
        if self.mode is PlannerMode.OPTIMISE:
            return  # its own order (the invariants below still hold)
        if not holds:
            assert (a.delivery_id if a else None) == expected
        elif a is not None:
            assert a.delivery_id in {d.id for d in holds}

    @rule(robot=st.sampled_from(ROBOTS), steps=st.integers(1, 300))
    def module_done(self, robot: str, steps: int) -> None:
        a = self.assignment[robot]
        if a is None:
            return
        valid = self._valid(robot, a)
        end = where_after(a, self.room[robot])
        event = succeeded(a, steps=steps, start=self.room[robot], end=end)
        try:
            directive = self.run(self.service.report(robot, a.delivery_id, a.lease_token, event))
        except LeaseLost:
            assert not valid
            self.assignment[robot] = None
            return
        assert valid
        self.room[robot] = end or self.room[robot]
        self.assignment[robot] = directive.assignment

    @rule(robot=st.sampled_from(ROBOTS), room=st.sampled_from(ROOMS))
    def room_recognised(self, robot: str, room: str) -> None:
        a = self.assignment[robot]
        if a is None:
            return
        valid = self._valid(robot, a)
        try:
            directive = self.run(
                self.service.report(robot, a.delivery_id, a.lease_token, RoomRecognised(room))
            )
        except LeaseLost:
            assert not valid
            self.assignment[robot] = None
            return
        assert valid
        self.room[robot] = room
        self.assignment[robot] = directive.assignment

    @rule(seconds=st.sampled_from([1.0, 5.0, 25.0]))
    def time_passes(self, seconds: float) -> None:
        self.clock.advance(seconds)

    @rule()
    def restart(self) -> None:
        self.service = self._new_service()
        self.zombie = {r: a or self.zombie[r] for r, a in self.assignment.items()}
        self.assignment = dict.fromkeys(ROBOTS)

    @rule(robot=st.sampled_from(ROBOTS), steps=st.integers(1, 300))
    def zombie_reports(self, robot: str, steps: int) -> None:
        """The old process of a restarted robot still reports: fenced unless still valid."""
        a = self.zombie[robot]
        if a is None:
            return
        valid = self._valid(robot, a)
        event = succeeded(a, steps=steps, start=self.room[robot], end=self.room[robot])
        try:
            self.run(self.service.report(robot, a.delivery_id, a.lease_token, event))
        except LeaseLost:
            assert not valid
        except DomainError:
            assert valid  # a valid claim may still name a module already reported
        else:
            assert valid
        self.zombie[robot] = None

    # ------------------------------------------------------------------ helpers

    def _owner(self, delivery_id: int) -> Any:
        d = self._deliveries()[delivery_id]
        return MEMBER_A if d.order.user_id == MEMBER_A.user_id else MEMBER_B

    def _try(self, coro: Any) -> None:
        with contextlib.suppress(DomainError):
            self.run(coro)

    # ------------------------------------------------------------------ invariants

    @invariant()
    def nothing_lost_terminal_stays_terminal(self) -> None:
        deliveries = self._deliveries()
        assert set(self.submitted) <= set(deliveries)
        for d in deliveries.values():
            if d.id in self.terminal:
                assert d.status is self.terminal[d.id]
            elif d.status.is_terminal:
                self.terminal[d.id] = d.status

    @invariant()
    def one_current_task_per_robot_and_one_robot_per_task(self) -> None:
        deliveries = self._deliveries()
        for robot in ROBOTS:
            current = [
                d
                for d in deliveries.values()
                if d.robot_id == robot and not d.status.is_terminal and not d.suspended
            ]
            assert len(current) <= 1
        live = [
            (robot, a.delivery_id)
            for robot, a in self.assignment.items()
            if a is not None and self._valid(robot, a)
        ]
        assert len({task for _, task in live}) == len(live)

    @invariant()
    def done_at_most_once(self) -> None:
        events = self.run(self.service.events_since(0, limit=100_000))
        done = [e.delivery_id for e in events if e.kind == "done"]
        assert len(done) == len(set(done))


QueueMachine.TestCase.settings = settings(
    max_examples=200,
    stateful_step_count=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
TestQueueInvariants = QueueMachine.TestCase


class OptimisedQueueMachine(QueueMachine):
    """The same invariants with the optimiser ordering the work."""

    mode = PlannerMode.OPTIMISE


OptimisedQueueMachine.TestCase.settings = QueueMachine.TestCase.settings
TestOptimisedQueueInvariants = OptimisedQueueMachine.TestCase
