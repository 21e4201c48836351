"""The live queue in dispatch order, and the basic behaviour library."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Response

from app.api.deps import ContainerDep, CurrentUser, OperatorUser, QueueCacheDep
from app.api.errors import problem, responses
from app.api.queue_cache import QueueAnswers
from app.api.routes.deliveries import actor_of, priority_public, stored_names, stored_values
from app.api.schemas import (
    CatalogueModulePublic,
    CataloguePublic,
    LibraryEntryPublic,
    LibraryPublic,
    LibrarySequencePublic,
    LibraryUpdate,
    ModulePublic,
    QueueItemPublic,
    QueuePublic,
    SubtaskPublic,
)
from app.container import Container
from app.core.modules import CATALOGUE
from app.db.feed import latest_event_id
from app.scheduler import library as lib
from app.scheduler.errors import ValidationFailed
from app.scheduler.model import LibraryEntry, QueueEntry
from app.scheduler.wording import position_reason

router = APIRouter(prefix="/api", tags=["queue"])

Command = Annotated[str, Path(min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$")]
Room = Annotated[str, Query(min_length=1, max_length=64)]


@router.get("/queue", response_model=QueuePublic, responses=responses(401))
async def get_queue(user: CurrentUser, container: ContainerDep, cache: QueueCacheDep) -> Response:
    """Every open delivery in dispatch order, with its priority and the terms behind it.

    The answer is at most one second old: it is computed once per change of the queue
    (or per second, as priorities move with time), then reused for every viewer.
    """
    event_id = await cache.latest(lambda: latest_event_id(container.db))
    version = (event_id, int(container.clock.now().timestamp()))

    async def build() -> QueueAnswers:
        return await build_queue(container)

    answer = await cache.get_or_build(version, user.id, build)
    return Response(answer, media_type="application/json")


class ViewerQueue:
    """The queue as everyone sees it, and each viewer's answer (``mine`` set on theirs)."""

    def __init__(self, items: list[QueueItemPublic], owners: list[int]) -> None:
        self._items = items
        self._owners = owners
        self._answers: dict[int, bytes] = {}

    def for_viewer(self, user_id: int) -> bytes:
        answer = self._answers.get(user_id)
        if answer is None:
            data = [
                item.model_copy(update={"mine": True}) if owner == user_id else item
                for item, owner in zip(self._items, self._owners, strict=True)
            ]
            public = QueuePublic.model_construct(data=data, count=len(data))
            answer = self._answers[user_id] = public.model_dump_json().encode()
        return answer


_QUEUE_STORED = stored_names(QueueEntry, QueueItemPublic)
"""The open task's fields the public queue shows as ordering loaded them (``late``,
which the item derives, comes from the item)."""


async def build_queue(container: Container) -> ViewerQueue:
    items = await container.queue.queue()
    names = await container.accounts.usernames({i.entry.order.user_id for i in items})
    data = []
    for ahead, item in zip([None, *items], items, strict=False):
        derived: dict[str, object] = {
            "position": item.position,
            "owner": names.get(item.entry.order.user_id, "?"),
            "mine": False,
            "late": item.late,
            "dispatch": item.dispatch.name.lower(),
            "priority": priority_public(item.priority),
            "position_reason": position_reason(item, ahead),
        }
        stored = stored_values(item.entry, _QUEUE_STORED, derived)
        data.append(QueueItemPublic.model_validate(stored | derived))
    return ViewerQueue(data, [item.entry.order.user_id for item in items])


def library_public(entry: LibraryEntry) -> LibraryEntryPublic:
    return LibraryEntryPublic(
        command=entry.command,
        version=entry.version,
        definition=dict(entry.definition),
        created_at=entry.created_at,
        created_by=entry.created_by,
        reason=entry.reason,
    )


@router.get("/library", response_model=LibraryPublic, responses=responses(401))
async def get_library(user: CurrentUser, container: ContainerDep) -> LibraryPublic:
    """The newest version of every command's module sequence."""
    entries = await container.queue.library()
    return LibraryPublic(data=[library_public(e) for e in entries], count=len(entries))


@router.get("/modules", response_model=CataloguePublic, responses=responses(401))
async def get_modules(user: CurrentUser) -> CataloguePublic:
    """The module catalogue: every module's name, parameters, what it does to the gripper
    and where it leaves the robot (the dashboard draws routes from it)."""
    data = [
        CatalogueModulePublic(
            name=s.name.value,
            params=list(s.params),
            grip_delta=s.grip_delta,
            ends=s.ends.value,
            plannable=s.plannable,
            reflex=s.reflex,
        )
        for s in CATALOGUE.values()
    ]
    return CataloguePublic(data=data, count=len(data))


@router.get(
    "/library/{command}/sequence",
    response_model=LibrarySequencePublic,
    responses=responses(401, 404, 422),
)
async def get_library_sequence(
    command: Command,
    user: CurrentUser,
    container: ContainerDep,
    to_room: Room,
    from_room: Annotated[str | None, Query(min_length=1, max_length=64)] = None,
) -> LibrarySequencePublic:
    """The modules a ``command`` task from ``from_room`` to ``to_room`` runs, by the newest
    library entry: the ``$from`` / ``$to`` parameters filled in, as the planner fills them.

    It tells nothing of any delivery, so every signed-in user may ask (the dashboard
    draws the route of the robot's current delivery, whoever's it is, from it).
    """
    entry = next((e for e in await container.queue.library() if e.command == command), None)
    if entry is None:
        raise problem(
            404, f"no library entry for {command!r}", loc=("path", "command"), type_="not_found"
        )
    rooms = container.queue.rooms
    for field, room in (("from_room", from_room), ("to_room", to_room)):
        if room is not None and room not in rooms:
            valid = ", ".join(sorted(rooms))
            msg = f"unknown room {room!r}; valid rooms: {valid}"
            raise problem(422, msg, loc=("query", field), type_="value_error")
    try:
        subtasks = lib.parse_definition(entry.definition, rooms)
        plan = lib.expand(command, entry.version, subtasks, from_room=from_room, to_room=to_room)
    except ValidationFailed as exc:
        raise problem(422, exc.message, loc=("query", exc.field or "command")) from exc
    return LibrarySequencePublic(
        command=command,
        version=entry.version,
        from_room=from_room,
        to_room=to_room,
        sequence=[
            SubtaskPublic(
                index=i,
                name=s.name,
                done=False,
                modules=[
                    ModulePublic(module=m.module, params=dict(m.params), state="pending")
                    for m in s.modules
                ],
            )
            for i, s in enumerate(plan.subtasks)
        ],
    )


@router.put(
    "/library/{command}",
    response_model=LibraryEntryPublic,
    responses=responses(400, 401, 403, 413, 422),
)
async def put_library(
    command: Command, body: LibraryUpdate, operator: OperatorUser, container: ContainerDep
) -> LibraryEntryPublic:
    """Store a new version of a command's sequence (operators only)."""
    entry = await container.queue.put_library(
        actor_of(operator), command, body.definition.as_json(), body.reason
    )
    return library_public(entry)
