"""Deliveries: submit, list, detail (with the why), feedback, cancel, supply a sequence."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from datetime import timedelta
from typing import Annotated

from fastapi import APIRouter, Depends, Path, Query, Response, status
from pydantic import BaseModel

from app.accounts.service import User
from app.api.deps import ContainerDep, CurrentUser
from app.api.errors import responses
from app.api.export import MAX_EXPORT_ROWS, deliveries_csv
from app.api.schemas import (
    DeliveriesPublic,
    DeliveryCreate,
    DeliveryPublic,
    EtaPublic,
    EventPublic,
    FeedbackCreate,
    ModulePublic,
    PriorityPublic,
    Rfc3339,
    SequenceSupply,
    SubtaskPublic,
)
from app.container import Container
from app.core.limits import MAX_NOTE_LENGTH
from app.db.figures import door_waits, set_aside_rooms
from app.scheduler.history import HistoryFilter
from app.scheduler.model import Actor, Delivery, DeliveryStatus, EventRecord, Order, QueueEntry
from app.scheduler.priority import PriorityComponents
from app.scheduler.views import DeliveryView
from app.scheduler.wording import position_reason, status_text

router = APIRouter(prefix="/api/deliveries", tags=["deliveries"])

DeliveryId = Annotated[int, Path(ge=1, le=2**53, description="the delivery's id")]


def actor_of(user: User) -> Actor:
    return Actor(user_id=user.id, role=user.role)


def priority_public(p: PriorityComponents) -> PriorityPublic:
    return PriorityPublic.model_validate(p, from_attributes=True)


def event_public(e: EventRecord) -> EventPublic:
    return EventPublic(id=e.id, kind=e.kind, at=e.at, data=dict(e.data), robot_id=e.robot_id)


StoredNames = tuple[tuple[str, ...], tuple[str, ...]]
"""The fields a public form shows as stored: its :class:`Order`'s, then the task's own."""


def stored_names(task_type: type[Delivery | QueueEntry], public: type[BaseModel]) -> StoredNames:
    """The fields of ``task_type`` (and of its order) that ``public`` has, same-named."""
    shown = public.model_fields
    return (
        tuple(f.name for f in fields(Order) if f.name in shown),
        tuple(f.name for f in fields(task_type) if f.name in shown),
    )


def stored_values(
    task: Delivery | QueueEntry, names: StoredNames, derived: Mapping[str, object]
) -> dict[str, object]:
    """The values of ``names`` (see :func:`stored_names`) but for those in ``derived``:
    where the view derives a field of the same name (``late``, ``sequence``,
    ``priority``), its value wins."""
    of_order, of_task = names
    values = {name: getattr(task.order, name) for name in of_order if name not in derived}
    values.update((name, getattr(task, name)) for name in of_task if name not in derived)
    return values


_PUBLIC_STORED = stored_names(Delivery, DeliveryPublic)


def delivery_public(
    view: DeliveryView,
    owner: str,
    *,
    status: str = "",
    reason: str | None = None,
) -> DeliveryPublic:
    derived: dict[str, object] = {
        "owner": owner,
        "late": view.late,
        "picked_up_at": view.picked_up_at,
        "delivered_at": view.delivered_at,
        "lateness_s": view.lateness_s,
        "status_text": status,
        "position_reason": reason,
        "position": view.position,
        "dispatch": view.dispatch.name.lower() if view.dispatch is not None else None,
        "priority": None if view.priority is None else priority_public(view.priority),
        "sequence": [
            SubtaskPublic(
                index=s.index,
                name=s.name,
                done=s.done,
                modules=[
                    ModulePublic(module=m.module, params=dict(m.params), state=m.state.value)
                    for m in s.modules
                ],
            )
            for s in view.sequence
        ],
        "eta": EtaPublic(pickup_at=view.eta_pickup_at, delivered_at=view.eta_delivered_at),
        "events": [event_public(e) for e in view.events],
    }
    stored = stored_values(view.delivery, _PUBLIC_STORED, derived)
    return DeliveryPublic.model_validate(stored | derived)


async def publish(
    container: Container, viewer: User, views: list[DeliveryView]
) -> list[DeliveryPublic]:
    """The public form of ``views``: owners other than ``viewer`` looked up by id, and
    each one's plain-language status and, for open ones, why it stands where it does."""
    names = await container.accounts.usernames(
        {v.delivery.order.user_id for v in views} - {viewer.id}
    )
    names[viewer.id] = viewer.username
    reasons: dict[int, str] = {}
    if any(not v.status.is_terminal for v in views):
        items = await container.queue.queue()
        reasons = {
            item.delivery_id: position_reason(item, ahead)
            for ahead, item in zip([None, *items], items, strict=False)
        }
    waits = await door_waits(container.db) if any(v.delivery.robot_id for v in views) else {}
    queued = [v.id for v in views if v.status is DeliveryStatus.QUEUED]
    aside = await set_aside_rooms(container.db, queued) if queued else {}
    return [
        delivery_public(
            v,
            names.get(v.delivery.order.user_id, "?"),
            status=status_text(
                v,
                door_wait_since=waits.get(v.delivery.robot_id or ""),
                set_aside_at=aside.get(v.id),
            ),
            reason=reasons.get(v.id),
        )
        for v in views
    ]


@router.post(
    "",
    response_model=DeliveryPublic,
    status_code=status.HTTP_201_CREATED,
    responses=responses(400, 401, 413, 422, 503),
)
async def submit(
    body: DeliveryCreate, user: CurrentUser, container: ContainerDep
) -> DeliveryPublic:
    """Ask the robot to bring something from ``from_room`` to ``to_room`` by a deadline."""
    now = container.clock.now()
    deadline = body.deadline or now + timedelta(seconds=body.due_in_s or 0)
    view = await container.submit_delivery(
        actor_of(user),
        command=body.command,
        from_room=body.from_room,
        to_room=body.to_room,
        deadline=deadline,
        note=body.note,
    )
    return (await publish(container, user, [view]))[0]


@dataclass(frozen=True, slots=True)
class HistoryQuery:
    """The filters of ``GET /api/deliveries`` and of its CSV export (one definition)."""

    mine: bool
    status: DeliveryStatus | None
    filters: HistoryFilter


def history_query(
    mine: Annotated[bool, Query(description="only my own (operators see everyone's)")] = False,
    status_: Annotated[DeliveryStatus | None, Query(alias="status")] = None,
    from_room: Annotated[str | None, Query(max_length=64)] = None,
    to_room: Annotated[str | None, Query(max_length=64)] = None,
    since: Annotated[Rfc3339 | None, Query(description="created at or after (RFC 3339)")] = None,
    until: Annotated[Rfc3339 | None, Query(description="created before (RFC 3339)")] = None,
    q: Annotated[
        str | None,
        Query(max_length=MAX_NOTE_LENGTH, description="text in the notes of my own deliveries"),
    ] = None,
    cursor: Annotated[
        int | None, Query(ge=1, le=2**53, description="next_cursor of the previous page")
    ] = None,
) -> HistoryQuery:
    return HistoryQuery(
        mine=mine,
        status=status_,
        filters=HistoryFilter(
            from_room=from_room, to_room=to_room, since=since, until=until, q=q, before=cursor
        ),
    )


HistoryDep = Annotated[HistoryQuery, Depends(history_query)]


@router.get("", response_model=DeliveriesPublic, responses=responses(401, 422))
async def list_deliveries(
    user: CurrentUser,
    container: ContainerDep,
    query: HistoryDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
) -> DeliveriesPublic:
    """Deliveries, newest first: members see their own, operators everyone's (or ``mine``).

    Filters combine (all must hold); ``next_cursor`` is set when more match: pass it
    as ``cursor`` for the next, older page.
    """
    views = await container.queue.list_deliveries(
        actor_of(user),
        mine=query.mine,
        status=query.status,
        limit=limit + 1,
        offset=offset,
        filters=query.filters,
    )
    more = len(views) > limit
    data = await publish(container, user, views[:limit])
    return DeliveriesPublic(
        data=data, count=len(data), next_cursor=data[-1].id if more and data else None
    )


@router.get(
    ".csv",
    response_class=Response,
    responses={
        **responses(401, 422),
        200: {"content": {"text/csv": {}}, "description": "the filtered history as CSV"},
    },
)
async def export_deliveries(
    user: CurrentUser, container: ContainerDep, query: HistoryDep
) -> Response:
    """What the same filters list, as CSV (every page, newest first, at most 10,000 rows)."""
    views: list[DeliveryView] = []
    filters = query.filters
    while len(views) < MAX_EXPORT_ROWS:
        page = await container.queue.list_deliveries(
            actor_of(user), mine=query.mine, status=query.status, limit=500, filters=filters
        )
        views.extend(page)
        if len(page) < 500:
            break
        filters = replace(filters, before=page[-1].id)
    rows = await publish(container, user, views[:MAX_EXPORT_ROWS])
    return Response(
        content=deliveries_csv(rows),
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": 'attachment; filename="deliveries.csv"'},
    )


@router.get("/{delivery_id}", response_model=DeliveryPublic, responses=responses(401, 404, 422))
async def get_delivery(
    delivery_id: DeliveryId,
    user: CurrentUser,
    container: ContainerDep,
    events_limit: Annotated[
        int, Query(ge=1, le=1000, description="how many of the newest events to show")
    ] = 100,
    events_before: Annotated[
        int | None,
        Query(ge=1, le=2**53, description="only events older than this id (to page back)"),
    ] = None,
) -> DeliveryPublic:
    """One delivery with its priority terms, queue position, modules and history.

    The history is the newest ``events_limit`` events, oldest first, so the final one
    (done, failed, cancelled) is always on the first page; ``events_older`` says how to
    ask for the page before.
    """
    view = await container.queue.get(
        actor_of(user), delivery_id, events_limit=events_limit + 1, events_before=events_before
    )
    older = len(view.events) > events_limit
    if older:
        view = replace(view, events=view.events[1:])
    public = (await publish(container, user, [view]))[0]
    if older:
        public.events_older = view.events[0].id
    return public


@router.post(
    "/{delivery_id}/feedback",
    response_model=DeliveryPublic,
    responses=responses(400, 401, 404, 409, 413, 422),
)
async def give_feedback(
    delivery_id: DeliveryId, body: FeedbackCreate, user: CurrentUser, container: ContainerDep
) -> DeliveryPublic:
    """Wait (hold), Critical (above all normal work) or Minor (lower)."""
    view = await container.queue.feedback(actor_of(user), delivery_id, body.kind, body.note)
    return (await publish(container, user, [view]))[0]


@router.post(
    "/{delivery_id}/cancel",
    response_model=DeliveryPublic,
    responses=responses(400, 401, 404, 409, 413, 422),
)
async def cancel(
    delivery_id: DeliveryId, user: CurrentUser, container: ContainerDep
) -> DeliveryPublic:
    """Cancel a delivery that is not finished."""
    view = await container.queue.cancel(actor_of(user), delivery_id)
    return (await publish(container, user, [view]))[0]


@router.post(
    "/{delivery_id}/sequence",
    response_model=DeliveryPublic,
    responses=responses(400, 401, 404, 409, 413, 422),
)
async def supply_sequence(
    delivery_id: DeliveryId, body: SequenceSupply, user: CurrentUser, container: ContainerDep
) -> DeliveryPublic:
    """Answer a ``needs_input`` task: the module sequence its command should use.

    The answer becomes a new version of the library entry for the command.
    """
    view = await container.queue.supply_sequence(
        actor_of(user), delivery_id, body.definition.as_json()
    )
    return (await publish(container, user, [view]))[0]
