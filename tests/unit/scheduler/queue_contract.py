"""The queue contract: the service's behaviour over any QueueStore.

Subclassed once per storage — the in-memory fake (unit tests) and the SQL repository on
SQLite and PostgreSQL (integration tests) — so every backend passes the very same
tests.  A subclass provides the ``store_factory`` fixture: a callable that opens the
same store again (a new call models a process restart).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from datetime import UTC, datetime, timedelta

import pytest

from app.core.clock import ManualClock
from app.core.config import PlannerMode, PlannerSettings
from app.core.robot_state import RobotState, RobotStatus
from app.scheduler.adjustment import SwitchReason
from app.scheduler.errors import (
    InvalidTransition,
    LeaseLost,
    NotFound,
    QuotaExceeded,
    ReportMismatch,
    ValidationFailed,
)
from app.scheduler.estimates import KEY_CHARS, LegKind, MapPrior, leg_key
from app.scheduler.history import HistoryFilter
from app.scheduler.model import DeliveryStatus, FeedbackKind
from app.scheduler.ports import QueueStore
from app.scheduler.service import QueueService
from app.scheduler.views import (
    Assignment,
    DeliveryView,
    ModuleStuck,
    RoomRecognised,
    SubmitRequest,
)
from tests.unit.scheduler.support import (
    MEMBER_A,
    MEMBER_B,
    OPERATOR,
    in_,
    make_service,
    succeeded,
    where_after,
)

StoreFactory = Callable[[], QueueStore]

FETCH_MAIL = {
    "subtasks": [
        {
            "name": "collect",
            "modules": [
                {"module": "navigate", "params": {}},
                {"module": "go_to_room", "params": {"room": "$from"}},
                {"module": "find_object", "params": {}},
            ],
        },
        {
            "name": "hand_over",
            "modules": [
                {"module": "go_to_room", "params": {"room": "$to"}},
                {"module": "release_object", "params": {}},
            ],
        },
    ]
}


async def run_module(
    service: QueueService, a: Assignment, room: str | None, steps: int = 100
) -> tuple[Assignment | None, str | None]:
    """Report the assigned module as succeeded; return the next assignment and room."""
    end = where_after(a, room)
    directive = await service.report(
        a.robot_id, a.delivery_id, a.lease_token, succeeded(a, steps=steps, start=room, end=end)
    )
    return directive.assignment, end


async def kinds(service: QueueService, delivery_id: int) -> list[str]:
    view = await service.get(OPERATOR, delivery_id)
    return [e.kind for e in view.events]


class QueueContract:
    """Behaviour every queue storage must give the service."""

    @pytest.fixture
    def service(self, store_factory: StoreFactory, clock: ManualClock) -> QueueService:
        return make_service(store_factory(), clock)

    # ---------------------------------------------------------------- submission

    async def test_submitted_delivery_is_queued_with_its_plan_and_position(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600), note="keys"
        )
        assert view.status is DeliveryStatus.QUEUED
        assert view.position == 1
        assert view.delivery.library_version == 1
        assert [s.name for s in view.sequence] == ["pick_up", "drop_off"]
        assert view.sequence[0].modules[1].params == {"room": "room2"}
        assert view.sequence[1].modules[1].params == {"room": "room1"}
        # a lone task: t = T_max gives a deadline term of 0; O = O_max = 0 gives β
        assert view.priority is not None
        assert view.priority.deadline == pytest.approx(0.0)
        assert view.priority.order == pytest.approx(0.5)
        detail = await service.get(MEMBER_A, view.id)
        assert [e.kind for e in detail.events] == ["submitted", "planned"]

    async def test_other_members_delivery_is_not_found_but_operator_sees_it(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        with pytest.raises(NotFound):
            await service.get(MEMBER_B, view.id)
        with pytest.raises(NotFound):
            await service.cancel(MEMBER_B, view.id)
        with pytest.raises(NotFound):
            await service.feedback(MEMBER_B, view.id, FeedbackKind.CRITICAL)
        assert (await service.get(OPERATOR, view.id)).id == view.id
        assert [d.id for d in await service.list_deliveries(MEMBER_B)] == []
        assert [d.id for d in await service.list_deliveries(OPERATOR)] == [view.id]

    @pytest.mark.parametrize(
        ("kwargs", "field", "words"),
        [
            ({"from_room": "kitchen", "to_room": "room1"}, "from_room", "room1, room2"),
            ({"from_room": "room1", "to_room": "attic"}, "to_room", "valid: corridor"),
            ({"from_room": "room1", "to_room": "room1"}, "to_room", "differ"),
            ({"from_room": "room1", "to_room": "room2", "command": "Deliver!"}, "command", "lower"),
            ({"from_room": None, "to_room": "room2"}, "from_room", "departure room"),
            ({"from_room": "room1", "to_room": "room2", "note": "x" * 501}, "note", "500"),
        ],
    )
    async def test_invalid_submission_names_the_field_and_writes_nothing(
        self,
        service: QueueService,
        clock: ManualClock,
        kwargs: dict[str, str],
        field: str,
        words: str,
    ) -> None:
        with pytest.raises(ValidationFailed) as caught:
            await service.submit(MEMBER_A, deadline=in_(clock, 600), **kwargs)  # type: ignore[arg-type]
        assert caught.value.field == field
        assert words in caught.value.message
        assert await service.queue() == []
        assert await service.events_since(0) == []

    async def test_deadline_must_be_in_the_future(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        with pytest.raises(ValidationFailed) as caught:
            await service.submit(
                MEMBER_A, from_room="room1", to_room="room2", deadline=in_(clock, -1)
            )
        assert caught.value.field == "deadline"

    async def test_go_needs_no_departure_room(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, command="go", from_room=None, to_room="room3", deadline=in_(clock, 60)
        )
        assert [m.module for m in view.sequence[0].modules] == ["navigate", "go_to_room"]

    async def test_a_member_has_at_most_max_open_per_user_open_deliveries(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock, max_open_per_user=3)
        first = [
            await service.submit(
                MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
            )
            for _ in range(3)
        ]
        with pytest.raises(QuotaExceeded, match="3 open deliveries"):
            await service.submit(
                MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
            )
        # the others are not affected, operators are exempt, and a batch counts itself
        await service.submit(MEMBER_B, from_room="room2", to_room="room1", deadline=in_(clock, 600))
        for _ in range(4):
            await service.submit(
                OPERATOR, from_room="room2", to_room="room1", deadline=in_(clock, 600)
            )
        request = SubmitRequest(
            from_room="room3", to_room="room1", deadline=in_(clock, 600), command="deliver"
        )
        batch = await service.submit_many([(MEMBER_B, request)] * 3)
        assert [type(r).__name__ for r in batch] == [
            "DeliveryView",
            "DeliveryView",
            "QuotaExceeded",
        ]
        # a finished (here: cancelled) delivery frees its place
        await service.cancel(MEMBER_A, first[0].id)
        again = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        assert again.status is DeliveryStatus.QUEUED
        assert (
            len([q for q in await service.queue() if q.entry.order.user_id == MEMBER_A.user_id])
            == 3
        )

    async def test_history_pages_back_from_the_newest_events(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        for _ in range(6):
            await service.feedback(MEMBER_A, view.id, FeedbackKind.MINOR)
        await service.cancel(MEMBER_A, view.id)
        everything = (await service.get(MEMBER_A, view.id)).events
        assert everything[0].kind == "submitted" and everything[-1].kind == "cancelled"
        assert len(everything) > 8
        newest = (await service.get(MEMBER_A, view.id, events_limit=4)).events
        assert [e.id for e in newest] == [e.id for e in everything[-4:]]
        assert newest[-1].kind == "cancelled"  # the terminal event is on the first page
        pages, before = [newest], newest[0].id
        while True:  # page back to the first event
            page = (
                await service.get(MEMBER_A, view.id, events_limit=4, events_before=before)
            ).events
            if not page:
                break
            assert len(page) <= 4 and page[-1].id < before
            pages.append(page)
            before = page[0].id
        assert [e.id for page in reversed(pages) for e in page] == [e.id for e in everything]

    # ---------------------------------------------------------------- history

    async def test_history_filters_combine_and_page_by_cursor_newest_first(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        start = clock.now()
        ids = []
        for i, (origin, target, who, note) in enumerate(
            [
                ("room1", "room2", MEMBER_A, "Keys for Ana"),
                ("room2", "room3", MEMBER_A, "100% cotton"),
                ("room1", "room3", MEMBER_B, "keys, spare"),
                ("room1", "room2", MEMBER_A, None),
                ("room4", "room2", MEMBER_A, "parcel"),
            ]
        ):
            view = await service.submit(
                who, from_room=origin, to_room=target, deadline=in_(clock, 3600), note=note
            )
            ids.append(view.id)
            clock.advance(60 if i < 4 else 0)

        def listed(views: list[DeliveryView]) -> list[int]:
            return [v.id for v in views]

        a1, a2, b3, a4, a5 = ids
        assert listed(await service.list_deliveries(MEMBER_A)) == [a5, a4, a2, a1]
        by_room = HistoryFilter(from_room="room1", to_room="room2")
        assert listed(await service.list_deliveries(MEMBER_A, filters=by_room)) == [a4, a1]
        assert listed(await service.list_deliveries(OPERATOR, filters=by_room)) == [a4, a1]
        to3 = HistoryFilter(to_room="room3")
        assert listed(await service.list_deliveries(OPERATOR, filters=to3)) == [b3, a2]
        # since ≤ created_at < until: the 2nd and 3rd submissions, one minute apart
        window = HistoryFilter(
            since=start + timedelta(seconds=60), until=start + timedelta(seconds=180)
        )
        assert listed(await service.list_deliveries(OPERATOR, filters=window)) == [b3, a2]
        # text in one's own notes, any case; % is a plain character
        keys = HistoryFilter(q="KEYS")
        assert listed(await service.list_deliveries(MEMBER_A, filters=keys)) == [a1]
        assert listed(await service.list_deliveries(MEMBER_B, filters=keys)) == [b3]
        assert listed(await service.list_deliveries(OPERATOR, filters=keys)) == []
        percent = HistoryFilter(q="0%")
        assert listed(await service.list_deliveries(MEMBER_A, filters=percent)) == [a2]
        assert listed(await service.list_deliveries(MEMBER_A, filters=HistoryFilter(q="%"))) == [a2]
        # the cursor: pages of two, below the last id seen, until none is left
        pages, cursor = [], None
        while True:
            page = await service.list_deliveries(
                OPERATOR, limit=2, filters=HistoryFilter(before=cursor)
            )
            if not page:
                break
            pages.append(listed(page))
            cursor = page[-1].id
        assert pages == [[a5, a4], [b3, a2], [a1]]

    @pytest.mark.parametrize(
        ("filters", "field"),
        [
            (HistoryFilter(from_room="narnia"), "from_room"),
            (HistoryFilter(to_room="attic"), "to_room"),
            (HistoryFilter(q=""), "q"),
            (HistoryFilter(since=datetime(2026, 1, 1)), "since"),
            (
                HistoryFilter(
                    since=datetime(2026, 1, 2, tzinfo=UTC), until=datetime(2026, 1, 1, tzinfo=UTC)
                ),
                "until",
            ),
        ],
    )
    async def test_bad_history_filter_names_its_field(
        self, service: QueueService, filters: HistoryFilter, field: str
    ) -> None:
        with pytest.raises(ValidationFailed) as refused:
            await service.list_deliveries(MEMBER_A, filters=filters)
        assert refused.value.field == field

    async def test_delivered_history_has_pickup_and_delivery_times_and_lateness(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        submitted = clock.now()
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 100)
        )
        assert view.picked_up_at is None and view.delivered_at is None
        assert view.lateness_s is None
        a = await service.claim("r1", "corridor")
        room: str | None = "corridor"
        while a is not None:
            clock.advance(10)  # six modules, 10 s each: picked up at 30 s, delivered at 60 s
            a, room = await run_module(service, a, room, steps=100)
        (listed,) = await service.list_deliveries(MEMBER_A)
        detail = await service.get(MEMBER_A, view.id)
        for done in (listed, detail):
            assert done.picked_up_at == submitted + timedelta(seconds=30)
            assert done.delivered_at == submitted + timedelta(seconds=60)
            assert done.lateness_s == -40.0  # 40 s early
        late = await service.submit(
            MEMBER_A, command="go", from_room=None, to_room="room3", deadline=in_(clock, 5)
        )
        a = await service.claim("r1", "room1")
        while a is not None:
            clock.advance(5)
            a, room = await run_module(service, a, room, steps=50)
        gone = await service.get(MEMBER_A, late.id)
        assert gone.picked_up_at is None  # nothing is carried on a go
        assert gone.lateness_s is not None and gone.lateness_s > 0

    # ---------------------------------------------------------------- feedback and cancel

    async def test_cancel_twice_and_feedback_after_cancel_are_conflicts(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        cancelled = await service.cancel(MEMBER_A, view.id)
        assert cancelled.status is DeliveryStatus.CANCELLED
        with pytest.raises(InvalidTransition, match="already cancelled"):
            await service.cancel(MEMBER_A, view.id)
        with pytest.raises(InvalidTransition, match="cancelled"):
            await service.feedback(MEMBER_A, view.id, FeedbackKind.CRITICAL)
        assert await kinds(service, view.id) == ["submitted", "planned", "cancelled"]

    async def test_critical_overtakes_and_wait_holds_until_timeout(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock, hold_timeout_s=300)
        first = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        second = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 1200)
        )
        assert [i.delivery_id for i in await service.queue()] == [first.id, second.id]
        boosted = await service.feedback(MEMBER_B, second.id, FeedbackKind.CRITICAL)
        assert boosted.position == 1
        assert boosted.priority is not None and boosted.priority.feedback == 10.0
        held = await service.feedback(MEMBER_A, first.id, FeedbackKind.WAIT)
        assert held.status is DeliveryStatus.WAITING
        await service.feedback(MEMBER_B, second.id, FeedbackKind.WAIT)
        # both held: nothing to dispatch
        assert await service.claim("r1", "corridor") is None
        clock.advance(301)
        claimed = await service.claim("r1", "corridor")
        assert claimed is not None and claimed.delivery_id == first.id
        history = await kinds(service, first.id)
        assert history.index("hold_released") < history.index("claimed")
        assert history.count("held") == 1
        priority_events = [
            e
            for e in (await service.get(OPERATOR, second.id)).events
            if e.kind == "priority_changed"
        ]
        assert priority_events[0].data["before"]["feedback"] == 0.0
        assert priority_events[0].data["after"]["feedback"] == 10.0

    # ---------------------------------------------------------------- claiming and leases

    async def test_claim_takes_the_top_of_the_queue_and_two_robots_split_work(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        late = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 1200)
        )
        urgent = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 100)
        )
        a1 = await service.claim("r1", "corridor")
        a2 = await service.claim("r2", "corridor")
        assert a1 is not None and a2 is not None
        assert (a1.delivery_id, a2.delivery_id) == (urgent.id, late.id)
        assert (a1.module, a1.subtask_index, a1.module_index) == ("navigate", 0, 0)
        assert await service.claim("r3", "corridor") is None
        # a robot asking again gets its own task back under a new token
        again = await service.claim("r1", "corridor")
        assert again is not None and again.delivery_id == urgent.id
        assert again.lease_token == a1.lease_token + 1
        assert again.reason == "reclaimed"
        with pytest.raises(LeaseLost) as caught:
            await service.heartbeat("r1", urgent.id, a1.lease_token)
        assert caught.value.reason == "stale"

    async def test_concurrent_claims_never_share_a_task(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        submitter = make_service(store_factory(), clock)
        for i in range(6):
            await submitter.submit(
                MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600 + i)
            )
        robots = [make_service(store_factory(), clock) for _ in range(4)]
        claims = await asyncio.gather(*(s.claim(f"r{i}", "corridor") for i, s in enumerate(robots)))
        ids = [c.delivery_id for c in claims if c is not None]
        assert len(ids) == 4
        assert len(set(ids)) == 4

    async def test_expired_lease_is_taken_over_and_the_late_worker_is_fenced(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "corridor", lease_s=10)
        assert a is not None
        a, room = await run_module(service, a, "corridor")
        assert a is not None
        await service.heartbeat("r1", a.delivery_id, a.lease_token, lease_s=10)
        clock.advance(11)
        with pytest.raises(LeaseLost) as caught:
            await run_module(service, a, room)
        assert caught.value.reason == "expired"
        b = await service.claim("r2", "room4")
        assert b is not None and b.delivery_id == view.id
        assert b.reason == "taken_over"
        assert b.lease_token > a.lease_token
        # another robot, elsewhere: it starts the subtask after the checkpoint afresh
        assert (b.subtask_index, b.module_index, b.module) == (0, 0, "navigate")
        with pytest.raises(LeaseLost) as caught:
            await run_module(service, a, room)
        assert caught.value.reason == "not_held"
        assert "taken_over" in await kinds(service, view.id)

    # ---------------------------------------------------------------- running a delivery

    async def test_full_delivery_records_checkpoints_learns_costs_and_finishes_once(
        self, service: QueueService, clock: ManualClock, store_factory: StoreFactory
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "corridor")
        room: str | None = "corridor"
        modules = []
        while a is not None:
            modules.append((a.subtask_index, a.module, dict(a.params)))
            clock.advance(6.4)
            previous = a
            a, room = await run_module(service, a, room, steps=100)
        assert modules == [
            (0, "navigate", {}),
            (0, "go_to_room", {"room": "room2"}),
            (0, "find_object", {}),
            (1, "navigate", {}),
            (1, "go_to_room", {"room": "room1"}),
            (1, "release_object", {}),
        ]
        done = await service.get(MEMBER_A, view.id)
        assert done.status is DeliveryStatus.DONE
        assert done.delivery.checkpoint == 1 and done.position is None and not done.late
        history = [e.kind for e in done.events]
        assert history.count("done") == 1
        assert history.count("checkpoint") == 2
        assert history.count("module_done") == 6
        # a repeated final report (a worker retrying) cannot complete it twice
        with pytest.raises(LeaseLost):
            await run_module(service, previous, "room1")
        async with store_factory().snapshot() as unit:
            costs = await unit.travel_costs()
        assert costs[("room2", "find_object")].samples == 1
        assert costs[("room2", "find_object")].mean_steps == 100.0

    async def test_duplicate_module_report_is_a_mismatch_and_changes_nothing(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        await service.submit(MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600))
        a = await service.claim("r1", "corridor")
        assert a is not None
        b, _ = await run_module(service, a, "corridor")
        assert b is not None
        stale = succeeded(a, steps=5, start="corridor", end="corridor")
        with pytest.raises(ReportMismatch):
            await service.report("r1", b.delivery_id, b.lease_token, stale)
        again = await service.claim("r1", "corridor")
        assert again is not None and again.module_index == 1

    async def test_a_report_writes_the_robots_state_with_it_and_a_refused_one_nothing(
        self, service: QueueService, clock: ManualClock, store_factory: StoreFactory
    ) -> None:
        await service.submit(MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600))
        a = await service.claim("r1", "corridor")
        assert a is not None
        state = RobotState("r1", RobotStatus.WORKING, step=40, believed_room="corridor")
        done = succeeded(a, steps=40, start="corridor", end="corridor")
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, done, robot=state, snapshot={"step": 40}
        )
        b = directive.assignment
        assert b is not None and b.module_index == 1
        async with store_factory().snapshot() as unit:
            assert (await unit.robot_rooms())["r1"] == "corridor"
        # the same report again is a duplicate: refused, and the robot's row is untouched
        elsewhere = RobotState("r1", RobotStatus.WORKING, step=41, believed_room="room3")
        with pytest.raises(ReportMismatch):
            await service.report(
                "r1", b.delivery_id, b.lease_token, done, robot=elsewhere, snapshot={"step": 41}
            )
        async with store_factory().snapshot() as unit:
            assert (await unit.robot_rooms())["r1"] == "corridor"

    async def test_stuck_three_times_fails_with_the_reason(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        a = await service.claim("r1", "corridor")
        for attempt in (1, 2, 3):
            assert a is not None and a.delivery_id == view.id
            stuck = ModuleStuck(a.subtask_index, a.module_index, "no progress", "corridor")
            directive = await service.report("r1", a.delivery_id, a.lease_token, stuck)
            previous, a = a, directive.assignment
            if attempt < 3:
                assert a is not None and a.reason == "retry" and a.module == "navigate"
                # the same module, but the robot must start it afresh
                assert a.same_module(previous) and not a.continues(previous)
        assert directive.finished == (view.id,)
        failed = await service.get(MEMBER_A, view.id)
        assert failed.status is DeliveryStatus.FAILED
        assert failed.delivery.failure_reason == "stuck in navigate 3 times: no progress"
        assert [e.kind for e in failed.events].count("retry") == 2

    async def test_wait_before_the_pick_up_frees_the_robot_at_once(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        other = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 900)
        )
        a = await service.claim("r1", "corridor")
        assert a is not None and a.delivery_id == view.id
        a, room = await run_module(service, a, "corridor")  # navigate: nothing picked up yet
        assert a is not None and not a.carrying
        held = await service.feedback(MEMBER_A, view.id, FeedbackKind.WAIT)
        # back on the queue as waiting, no robot: the robot's claim is gone at once
        assert held.status is DeliveryStatus.WAITING and held.delivery.robot_id is None
        assert held.delivery.hold_until == clock.now() + timedelta(seconds=600)
        with pytest.raises(LeaseLost):
            await service.heartbeat("r1", a.delivery_id, a.lease_token)
        b = await service.claim("r1", room)
        assert b is not None and b.delivery_id == other.id
        history = await kinds(service, view.id)
        assert history[-3:] == ["held", "released", "priority_changed"]
        await service.feedback(MEMBER_A, view.id, FeedbackKind.CRITICAL)
        assert (await service.get(OPERATOR, view.id)).status is DeliveryStatus.QUEUED

    async def _carrying(
        self, service: QueueService, clock: ManualClock
    ) -> tuple[int, Assignment, str | None]:
        """r1 has picked up room2→room1's parcel (its second subtask is next)."""
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "corridor")
        room: str | None = "corridor"
        assert a is not None
        while a is not None and not a.carrying:
            a, room = await run_module(service, a, room)
        assert a is not None and a.delivery_id == view.id
        return view.id, a, room

    async def test_wait_with_the_parcel_aboard_holds_the_robot_at_most_a_minute(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        delivery_id, a, _ = await self._carrying(service, clock)
        held = await service.feedback(MEMBER_A, delivery_id, FeedbackKind.WAIT)
        assert held.status is DeliveryStatus.WAITING and held.delivery.robot_id == "r1"
        assert held.delivery.hold_until == clock.now() + timedelta(seconds=60)
        status = await service.heartbeat("r1", a.delivery_id, a.lease_token)
        assert status.paused
        for _ in range(3):  # 59 s pass; heartbeats keep the lease
            clock.advance(59 / 3)
            assert (await service.heartbeat("r1", a.delivery_id, a.lease_token)).paused
        clock.advance(2)
        status = await service.heartbeat("r1", a.delivery_id, a.lease_token)
        assert not status.paused and status.status is DeliveryStatus.ACTIVE
        assert "paused" in await kinds(service, delivery_id)

    async def test_repeated_wait_never_holds_past_the_cap_after_the_first(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        delivery_id, a, _ = await self._carrying(service, clock)
        first = clock.now()
        ends = []
        for _ in range(20):  # a Wait every 50 s, for 1,000 s
            view = await service.feedback(MEMBER_A, delivery_id, FeedbackKind.WAIT)
            assert view.delivery.hold_until is not None
            ends.append(view.delivery.hold_until)
            for _ in range(2):
                clock.advance(25)
                status = await service.heartbeat("r1", a.delivery_id, a.lease_token)
            if not status.paused:
                break
        assert max(ends) == first + timedelta(seconds=900)
        assert clock.now() - first <= timedelta(seconds=950)
        status = await service.heartbeat("r1", a.delivery_id, a.lease_token)
        assert not status.paused

    async def test_repeated_wait_on_a_queued_task_is_capped_too(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 7200)
        )
        first = clock.now()
        await service.feedback(MEMBER_A, view.id, FeedbackKind.WAIT)
        clock.advance(500)
        again = await service.feedback(MEMBER_A, view.id, FeedbackKind.WAIT)
        assert again.delivery.hold_until == first + timedelta(seconds=900)
        clock.advance(401)
        claimed = await service.claim("r1", "corridor")
        assert claimed is not None and claimed.delivery_id == view.id

    # ---------------------------------------------------------------- optimise mode

    async def test_optimise_chains_work_and_stores_when_each_delivery_is_expected(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock, mode=PlannerMode.OPTIMISE)
        first = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
        )
        # Eq (3)-(4) would take far (due sooner) after first; chained starts where first
        # ends and ends where far starts: 690 estimated steps against 1,170.
        far = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 3600)
        )
        chained = await service.submit(
            MEMBER_B, from_room="room1", to_room="room3", deadline=in_(clock, 7200)
        )
        a = await service.claim("r1", "corridor")
        assert a is not None and a.delivery_id == first.id
        views = {v.id: v for v in await service.list_deliveries(OPERATOR)}
        etas = [views[i].eta_delivered_at for i in (first.id, chained.id, far.id)]
        assert all(e is not None for e in etas)
        assert etas == sorted(etas)  # type: ignore[type-var]
        pickup = views[far.id].eta_pickup_at
        assert pickup is not None and clock.now() < pickup < views[far.id].eta_delivered_at  # type: ignore[operator]
        room: str | None = "corridor"
        while a is not None and a.delivery_id == first.id:
            a, room = await run_module(service, a, room)
        assert room == "room1"
        assert a is not None and a.delivery_id == chained.id and a.module == "find_object"
        done = await service.get(OPERATOR, first.id)
        assert done.eta_delivered_at is None and done.eta_pickup_at is None

    async def test_optimise_tells_once_when_the_plan_passes_a_deadline(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock, mode=PlannerMode.OPTIMISE)
        ample = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 7200)
        )
        tight = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 20)
        )
        a = await service.claim("r1", "corridor")
        room: str | None = "corridor"
        for _ in range(3):  # three more decisions: still at risk, not told again
            assert a is not None
            a, room = await run_module(service, a, room, steps=1)
        risky = (await service.get(OPERATOR, tight.id, events_limit=1000)).events
        at_risk = [e for e in risky if e.kind == "at_risk"]
        assert len(at_risk) == 1, [e.kind for e in risky]
        assert at_risk[0].data["late_by_s"] > 0
        assert datetime.fromisoformat(at_risk[0].data["eta"]) > tight.delivery.order.deadline
        assert "at_risk" not in await kinds(service, ample.id)

    async def _optimise_passing_room3(
        self,
        store_factory: StoreFactory,
        clock: ManualClock,
        margin: float,
        others: tuple[str, ...] = (),
    ) -> tuple[QueueService, int, int, Assignment]:
        """r1 goes room2→room1 for A; B (room3→room4) arrives; r1 recognises room3.

        ``others``: robots that asked for work (and got none) before A was submitted."""
        service = make_service(
            store_factory(), clock, mode=PlannerMode.OPTIMISE, switch_margin_steps=margin
        )
        for robot in others:
            assert await service.claim(robot, "room4") is None
        a_view = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "corridor")
        assert a is not None
        a, _ = await run_module(service, a, "corridor")  # navigate
        assert a is not None and a.module == "go_to_room"
        b_view = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 3600)
        )
        return service, a_view.id, b_view.id, a

    async def test_optimise_switches_when_the_gain_exceeds_the_margin(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        # B from room3 and then A from room4: 930 estimated steps; going on: 1,110.
        service, first, second, a = await self._optimise_passing_room3(store_factory, clock, 60)
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        b = directive.assignment
        assert b is not None and b.delivery_id == second and b.reason == "planned"
        assert directive.decision is not None and directive.decision.reason is SwitchReason.PLANNED
        assert b.module == "find_object"  # the moves into room3 are skipped
        left = await service.get(OPERATOR, first)
        assert left.status is DeliveryStatus.ACTIVE and left.delivery.checkpoint == -1
        history = await kinds(service, first)
        assert "switched_out" in history

    async def test_with_another_robot_a_task_left_before_its_pickup_goes_back_to_the_queue(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service, first, second, a = await self._optimise_passing_room3(
            store_factory, clock, 60, others=("r2",)
        )
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        b = directive.assignment
        assert b is not None and b.delivery_id == second and b.reason == "planned"
        left = await service.get(OPERATOR, first)
        # Not kept suspended for r1: back in the queue, where the idle r2 claims it.
        assert left.status is DeliveryStatus.QUEUED and left.delivery.robot_id is None
        assert (await kinds(service, first))[-2:] == ["released", "switched_out"]
        c = await service.claim("r2", "room4")
        assert c is not None and c.delivery_id == first

    async def test_optimise_goes_on_when_the_gain_is_within_the_margin(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service, first, _, a = await self._optimise_passing_room3(store_factory, clock, 200)
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        b = directive.assignment
        assert b is not None and b.delivery_id == first and b.reason == "continued"
        assert directive.decision is not None and not directive.decision.switch
        assert directive.decision.reason is SwitchReason.GOING_ON

    async def test_a_cost_is_learned_under_the_longest_key_a_leg_can_have(
        self, store_factory: StoreFactory
    ) -> None:
        # Rooms may be named with up to 32 characters (the API's limit); a leg between two
        # such rooms, by the way into the first, is the longest place a cost is kept under.
        came_from, room, way_in = "a" * 32, "b" * 32, "c" * 32
        origin, target = leg_key(LegKind.CHAINED, came_from, room, way_in)
        assert len(origin) <= KEY_CHARS
        store = store_factory()
        async with store.transaction() as unit:
            await unit.record_travel(origin, target, 410.0)
            await unit.record_travel(origin, target, 430.0)
        async with store_factory().transaction() as unit:
            stat = (await unit.travel_costs())[(origin, target)]
        assert (stat.mean_steps, stat.samples) == (420.0, 2)

    async def test_optimise_learns_a_chained_task_by_the_way_into_its_room(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        # r1 comes into room4 from room2 (first), then takes second there, chained: its
        # search and its loaded leg out of room4 are learned under that way in as well.
        service = make_service(store_factory(), clock, mode=PlannerMode.OPTIMISE)
        first = await service.submit(
            MEMBER_A, from_room="room2", to_room="room4", deadline=in_(clock, 600)
        )
        second = await service.submit(
            MEMBER_B, from_room="room4", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "corridor")
        room: str | None = "corridor"
        steps = {"find_object": 70, "navigate": 50, "go_to_room": 150, "release_object": 15}
        while a is not None:
            clock.advance(1.0)
            a, room = await run_module(service, a, room, steps=steps[a.module])
        assert room == "room1"
        events = (await service.get(OPERATOR, second.id)).events
        claimed = next(e for e in events if e.kind == "claimed")
        assert claimed.data["robot_room"] == "room4" and claimed.data["way_in"] == "room2"
        first_events = (await service.get(OPERATOR, first.id)).events
        first_claim = next(e for e in first_events if e.kind == "claimed")
        assert "way_in" not in first_claim.data  # from the corridor's start: none
        async with store_factory().snapshot() as unit:
            costs = await unit.travel_costs()
        assert costs[("chained:room4<room2", "find_object")].mean_steps == 70.0
        assert costs[("chained:room4", "find_object")].samples == 1
        assert costs[("loaded:room4<room2", "room1")].mean_steps == 200.0
        assert costs[("loaded:room2<corridor", "room4")].mean_steps == 200.0
        assert costs[("found:room2<corridor", "find_object")].samples == 1
        # the way into the corridor is not a room's: the leg from it is learned by room only
        assert ("empty:corridor", "room2") in costs
        assert not any(origin.startswith("empty:corridor<") for origin, _ in costs)

    @pytest.mark.parametrize(("margin", "expected"), [(60, ["1", "3", "2"]), (10, ["1", "2", "3"])])
    async def test_optimise_keeps_the_room_only_order_unless_the_way_in_gains_over_the_margin(
        self, store_factory: StoreFactory, clock: ManualClock, margin: float, expected: list[str]
    ) -> None:
        # 3 (room4→room1, due first) can be chained after 1 (room3→room4) or after 2
        # (room2→room4).  By room every way in is the same: 1, 3, 2 (Eq 3-4 breaks the
        # tie).  Learned: leaving room4 for room1 after coming in from room2 takes 200
        # steps, 40 fewer — a gain within a 60-step margin, so the room-only order stays;
        # with a 10-step margin the robot chains 3 after 2 (1, 2, 3: the corridor's legs
        # all cost the same, so 1 still goes first).
        store = store_factory()
        async with store.transaction() as unit:
            for _ in range(50):
                await unit.record_travel("loaded:room4<room2", "room1", 200.0)
        service = make_service(store, clock, mode=PlannerMode.OPTIMISE, switch_margin_steps=margin)
        three = await service.submit(
            MEMBER_A, from_room="room4", to_room="room1", deadline=in_(clock, 300)
        )
        one = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 600)
        )
        two = await service.submit(
            MEMBER_B, from_room="room2", to_room="room4", deadline=in_(clock, 900)
        )
        names = {one.id: "1", two.id: "2", three.id: "3"}
        claimed: list[str] = []
        got = await service.claim("r1", "corridor")
        room: str | None = "corridor"
        while got is not None:
            if not claimed or claimed[-1] != names[got.delivery_id]:
                claimed.append(names[got.delivery_id])
            clock.advance(1.0)
            got, room = await run_module(service, got, room)
        assert claimed == expected, claimed

    async def test_optimise_with_no_gain_over_the_margin_does_what_no_adjustment_does(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        # Submitted A, C, B.  From the corridor Eq (3)-(4) ranks A, B, C; once A is
        # delivered in room1, C (from room1: the location term) ranks above B, and that
        # is what no adjustment claims.  With a margin no plan passes, optimise mode's
        # fresh claims follow that greedy re-rank, not the corridor's order.
        orders = {}
        for mode in (PlannerMode.OFF, PlannerMode.OPTIMISE):
            service = make_service(store_factory(), clock, mode=mode, switch_margin_steps=1_000_000)
            a = await service.submit(
                MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 600)
            )
            c = await service.submit(
                MEMBER_B, from_room="room1", to_room="room3", deadline=in_(clock, 3600)
            )
            b = await service.submit(
                MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 2400)
            )
            names = {a.id: "A", b.id: "B", c.id: "C"}
            claimed = []
            got = await service.claim("r1", "corridor")
            room: str | None = "corridor"
            while got is not None:
                if not claimed or claimed[-1] != names[got.delivery_id]:
                    claimed.append(names[got.delivery_id])
                clock.advance(1.0)
                got, room = await run_module(service, got, room)
            orders[mode] = claimed
        assert orders[PlannerMode.OFF] == ["A", "C", "B"]
        assert orders[PlannerMode.OPTIMISE] == ["A", "C", "B"]

    async def test_optimise_on_a_leg_plans_from_the_room_it_left_not_the_corridor_start(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        # r1 leaves room1 for A (room3→room2).  From room1's door room3 is 100 steps and
        # room4 500; from the corridor's start room3 is 200 and room4 only 50.  Priced
        # from the start, B (room4→room2) first would look 130 steps cheaper: a switch.
        prior = MapPrior(
            {("room1", "room3"): 100.0, ("room1", "room4"): 500.0}
            | {("corridor", "room3"): 200.0, ("corridor", "room4"): 50.0}
        )
        settings = PlannerSettings(mode=PlannerMode.OPTIMISE, switch_margin_steps=60)
        service = QueueService(store_factory(), clock, settings, prior=prior)
        a_view = await service.submit(
            MEMBER_A, from_room="room3", to_room="room2", deadline=in_(clock, 3600)
        )
        await service.submit(
            MEMBER_B, from_room="room4", to_room="room2", deadline=in_(clock, 7200)
        )
        a = await service.claim("r1", "room1")
        assert a is not None and a.delivery_id == a_view.id and a.module == "navigate"
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("corridor")
        )
        assert directive.assignment is not None
        assert directive.assignment.delivery_id == a_view.id
        nxt, room = await run_module(service, directive.assignment, "room1")  # out of room1
        assert room == "corridor"
        assert nxt is not None and nxt.delivery_id == a_view.id and nxt.module == "go_to_room"
        assert "switched_out" not in await kinds(service, a_view.id)

    async def test_overdue_delivery_is_flagged_late_and_still_delivered(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A, command="go", from_room=None, to_room="room3", deadline=in_(clock, 10)
        )
        a = await service.claim("r1", "corridor")
        assert a is not None
        clock.advance(11)
        a2, room = await run_module(service, a, "corridor")
        assert a2 is not None
        await run_module(service, a2, room)
        done = await service.get(MEMBER_A, view.id)
        assert done.status is DeliveryStatus.DONE and done.late
        assert [e.kind for e in done.events].count("late") == 1

    async def test_restart_keeps_queue_priorities_and_history(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        before = make_service(store_factory(), clock)
        one = await before.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 900)
        )
        await before.submit(MEMBER_B, from_room="room4", to_room="room3", deadline=in_(clock, 300))
        await before.feedback(MEMBER_A, one.id, FeedbackKind.CRITICAL)
        a = await before.claim("r1", "corridor")
        assert a is not None and a.delivery_id == one.id
        queue_before = await before.queue()
        after = make_service(store_factory(), clock)
        assert await after.queue() == queue_before
        resumed = await after.claim("r1", "corridor")
        assert resumed is not None and resumed.delivery_id == one.id
        assert (await after.get(OPERATOR, one.id)).events == (
            await before.get(OPERATOR, one.id)
        ).events

    # ---------------------------------------------------------------- library

    async def test_unknown_command_asks_for_a_sequence_which_plans_it(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        view = await service.submit(
            MEMBER_A,
            command="fetch_mail",
            from_room="room4",
            to_room="room2",
            deadline=in_(clock, 900),
        )
        assert view.status is DeliveryStatus.NEEDS_INPUT and view.sequence == ()
        needs = [
            e for e in (await service.get(MEMBER_A, view.id)).events if e.kind == "needs_input"
        ]
        assert needs and "fetch_mail" in needs[0].data["message"]
        assert await service.claim("r1", "corridor") is None
        with pytest.raises(ValidationFailed) as caught:
            await service.supply_sequence(
                MEMBER_A, view.id, {"subtasks": [{"name": "x", "modules": [{"module": "fly"}]}]}
            )
        assert caught.value.field == "definition.subtasks[0].modules[0].module"
        planned = await service.supply_sequence(MEMBER_A, view.id, FETCH_MAIL)
        assert planned.status is DeliveryStatus.QUEUED and planned.delivery.library_version == 1
        assert [s.name for s in planned.sequence] == ["collect", "hand_over"]
        entries = {e.command: e.version for e in await service.library()}
        assert entries == {"deliver": 1, "go": 1, "fetch_mail": 1}
        a = await service.claim("r1", "room4")
        # the robot is already in room4: navigate and go_to_room(room4) are skipped
        assert a is not None and a.delivery_id == view.id and a.module == "find_object"
        with pytest.raises(InvalidTransition):
            await service.supply_sequence(MEMBER_A, view.id, FETCH_MAIL)

    # ---------------------------------------------------------------- Eq (5)

    async def _passing_room3(
        self, service: QueueService, clock: ManualClock, deadline_s: float
    ) -> tuple[int, int, Assignment]:
        """r1 works on room2→room1 and, on its way, recognises room3 where a task waits."""
        first = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, deadline_s)
        )
        second = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 7200)
        )
        a = await service.claim("r1", "corridor")
        assert a is not None and a.delivery_id == first.id
        a, _ = await run_module(service, a, "corridor")  # navigate done
        assert a is not None and a.module == "go_to_room"
        return first.id, second.id, a

    async def test_switch_above_threshold_then_resume_from_checkpoint(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        first, second, a = await self._passing_room3(service, clock, deadline_s=3600)
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        d = directive.decision
        assert d is not None and d.switch and d.reason is SwitchReason.SWITCH
        # slack after the detour = 3600 s − (second from room3: find 90 + navigate 60
        #   + go_to_room 180 + release 15 = 345 steps; then first from room4: navigate 60
        #   + go_to_room 180 + find 90 + navigate 60 + go_to_room 180 + release 15 = 585;
        #   930 steps × 0.064 s = 59.52 s) = 3540.48 s
        assert d.slack_s == pytest.approx(3540.48)
        b = directive.assignment
        assert b is not None and b.delivery_id == second and b.reason == "switched"
        assert b.module == "find_object"  # already in room3
        b, room = await run_module(service, b, "room3")
        # holding second's object: first's pick-up must wait; second's drop-off goes on
        assert b is not None and b.delivery_id == second and b.subtask_index == 1
        while b is not None and b.delivery_id == second:
            b, room = await run_module(service, b, room)
        assert room == "room4"
        assert b is not None and b.delivery_id == first
        assert b.reason == "resumed"
        assert (b.subtask_index, b.module_index, b.module) == (0, 0, "navigate")
        assert (await service.get(OPERATOR, second)).status is DeliveryStatus.DONE
        first_history = await kinds(service, first)
        assert "switched_out" in first_history and "resumed" in first_history

    async def test_no_switch_below_threshold(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        # slack after the detour = 80 s − 59.52 s = 20.48 s ≤ 60 s
        first, second, a = await self._passing_room3(service, clock, deadline_s=80)
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        d = directive.decision
        assert d is not None and not d.switch and d.reason is SwitchReason.LOW_SLACK
        assert d.slack_s == pytest.approx(20.48)
        assert directive.assignment is not None and directive.assignment.continues(a)
        assert "switch_declined" in await kinds(service, first)
        assert (await service.get(OPERATOR, second)).status is DeliveryStatus.QUEUED

    async def test_adjustment_off_never_switches(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock, mode=PlannerMode.OFF)
        _, _, a = await self._passing_room3(service, clock, deadline_s=3600)
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        assert directive.decision is not None
        assert directive.decision.reason is SwitchReason.DISABLED
        assert directive.assignment is not None and directive.assignment.same_module(a)

    async def test_full_gripper_prevents_a_pickup_switch(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        first = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "room2")
        assert a is not None and a.module == "find_object"  # already in room2
        a, room = await run_module(service, a, "room2")
        assert a is not None and a.carrying and a.subtask_index == 1
        second = await service.submit(
            MEMBER_B, from_room="room3", to_room="room4", deadline=in_(clock, 7200)
        )
        a, room = await run_module(service, a, room)  # navigate to the corridor
        assert a is not None
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        d = directive.decision
        assert d is not None and not d.switch and d.reason is SwitchReason.GRIPPER_FULL
        assert d.declined == ((second.id, SwitchReason.GRIPPER_FULL),)
        assert directive.assignment is not None and directive.assignment.delivery_id == first.id

    async def test_a_pickup_in_the_room_the_robot_reached_is_never_put_off(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        first = await service.submit(
            MEMBER_A, from_room="room2", to_room="room1", deadline=in_(clock, 3600)
        )
        other = await service.submit(
            MEMBER_B, from_room="room2", to_room="room3", deadline=in_(clock, 7200)
        )
        a = await service.claim("r1", "corridor")
        assert a is not None and a.delivery_id == first.id
        a, _ = await run_module(service, a, "corridor")
        assert a is not None and a.module == "go_to_room"
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room2")
        )
        d = directive.decision
        assert d is not None and not d.switch and d.reason is SwitchReason.WORK_HERE
        assert directive.assignment is not None and directive.assignment.same_module(a)
        assert (await service.get(OPERATOR, other.id)).status is DeliveryStatus.QUEUED

    async def _deliver_into_room1(
        self, service: QueueService, clock: ManualClock
    ) -> tuple[int, Assignment]:
        """r1 carries a room3→room1 parcel; the next check event is its release in room1."""
        done = await service.submit(
            MEMBER_A, from_room="room3", to_room="room1", deadline=in_(clock, 3600)
        )
        a = await service.claim("r1", "room3")
        assert a is not None and a.delivery_id == done.id and a.module == "find_object"
        room: str | None = "room3"
        while a.module != "release_object":
            a, room = await run_module(service, a, room)
            assert a is not None and a.delivery_id == done.id
        assert room == "room1"
        return done.id, a

    async def test_after_a_delivery_a_task_that_starts_there_goes_first(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        done, a = await self._deliver_into_room1(service, clock)
        # Eq (3): the room2 task is due first, so it is next up; the room1 task waits.
        urgent = await service.submit(
            MEMBER_A, from_room="room2", to_room="room3", deadline=in_(clock, 1800)
        )
        here = await service.submit(
            MEMBER_B, from_room="room1", to_room="room4", deadline=in_(clock, 7200)
        )
        assert [i.delivery_id for i in await service.queue()][1:] == [urgent.id, here.id]
        b, _ = await run_module(service, a, "room1")
        assert b is not None and b.delivery_id == here.id
        assert (b.reason, b.module) == ("chained", "find_object")
        history = await kinds(service, here.id)
        assert history.index("switched_in") < history.index("claimed")
        assert (await service.get(OPERATOR, done)).status is DeliveryStatus.DONE
        assert (await service.get(OPERATOR, urgent.id)).status is DeliveryStatus.QUEUED

    async def test_without_adjustment_the_next_task_is_the_top_of_the_queue(
        self, store_factory: StoreFactory, clock: ManualClock
    ) -> None:
        service = make_service(store_factory(), clock, mode=PlannerMode.OFF)
        _, a = await self._deliver_into_room1(service, clock)
        urgent = await service.submit(
            MEMBER_A, from_room="room2", to_room="room3", deadline=in_(clock, 1800)
        )
        await service.submit(
            MEMBER_B, from_room="room1", to_room="room4", deadline=in_(clock, 7200)
        )
        b, _ = await run_module(service, a, "room1")
        assert b is not None and b.delivery_id == urgent.id and b.reason == "claimed"

    async def test_critical_and_wait_overrule_the_natural_next(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        _, a = await self._deliver_into_room1(service, clock)
        boss = await service.submit(
            MEMBER_A, from_room="room2", to_room="room3", deadline=in_(clock, 7000)
        )
        held = await service.submit(
            MEMBER_B, from_room="room1", to_room="room4", deadline=in_(clock, 7200)
        )
        await service.feedback(MEMBER_A, boss.id, FeedbackKind.CRITICAL)
        await service.feedback(MEMBER_B, held.id, FeedbackKind.WAIT)
        b, _ = await run_module(service, a, "room1")
        assert b is not None and b.delivery_id == boss.id
        assert (await service.get(OPERATOR, held.id)).status is DeliveryStatus.WAITING

    async def test_suspended_task_resumes_when_the_detour_would_make_it_late(
        self, service: QueueService, clock: ManualClock
    ) -> None:
        # first (room2→room1) is left for second (room3→room4) while passing room3 ...
        first, second, a = await self._passing_room3(service, clock, deadline_s=200)
        directive = await service.report(
            "r1", a.delivery_id, a.lease_token, RoomRecognised("room3")
        )
        b = directive.assignment
        assert b is not None and b.delivery_id == second
        # ... and while second is on its way, a room4→room3 task arrives.
        third = await service.submit(
            MEMBER_B, from_room="room4", to_room="room3", deadline=in_(clock, 7200)
        )
        for _ in range(4):  # 80 s pass, the robot's heartbeats keep its leases
            clock.advance(20)
            await service.heartbeat("r1", b.delivery_id, b.lease_token)
        room: str | None = "room3"
        while b is not None and b.delivery_id == second:
            b, room = await run_module(service, b, room)
        # In room4 third starts, but first has 120 s to its deadline and third's trip
        # (345 steps) plus first's rest from room3 (605 steps, with the costs learned
        # on the way) is 950 steps = 60.8 s: slack 59.2 s ≤ 60 s, so first resumes.
        assert room == "room4"
        assert b is not None and b.delivery_id == first and b.reason == "resumed"
        assert (await service.get(OPERATOR, third.id)).status is DeliveryStatus.QUEUED
        declined = [
            e for e in (await service.get(OPERATOR, third.id)).events if e.kind == "switch_declined"
        ]
        assert declined and declined[-1].data["slack_s"] == pytest.approx(59.2)
