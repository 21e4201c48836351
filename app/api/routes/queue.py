"""The live queue in dispatch order, and the basic behaviour library."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response

from app.api.deps import ContainerDep, CurrentUser, OperatorUser
from app.api.errors import responses
from app.api.routes.deliveries import actor_of, priority_public
from app.api.schemas import (
    LibraryEntryPublic,
    LibraryPublic,
    LibraryUpdate,
    PriorityPublic,
    QueueItemPublic,
    QueuePublic,
)
from app.container import Container, QueueAnswers
from app.db.feed import latest_event_id
from app.scheduler.model import LibraryEntry

router = APIRouter(prefix="/api", tags=["queue"])

Command = Annotated[str, Path(min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$")]


@router.get("/queue", response_model=QueuePublic, responses=responses(401))
async def get_queue(user: CurrentUser, container: ContainerDep) -> Response:
    """Every open delivery in dispatch order, with its priority and the terms behind it.

    The answer is at most one second old: it is computed once per change of the queue
    (or per second, as priorities move with time), then reused for every viewer.
    """
    cache = container.queue_cache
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


async def build_queue(container: Container) -> ViewerQueue:
    items = await container.queue.queue()
    names = await container.accounts.usernames({i.user_id for i in items})
    data = []
    for item in items:
        priority = priority_public(item.priority)
        assert isinstance(priority, PriorityPublic)
        data.append(
            QueueItemPublic(
                position=item.position,
                id=item.delivery_id,
                owner=names.get(item.user_id, "?"),
                mine=False,
                command=item.command,
                from_room=item.from_room,
                to_room=item.to_room,
                deadline=item.deadline,
                status=item.status,
                late=item.late,
                feedback=item.feedback,
                robot_id=item.robot_id,
                dispatch=item.dispatch.name.lower(),
                priority=priority,
            )
        )
    return ViewerQueue(data, [item.user_id for item in items])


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
    container.wake_workers()
    return library_public(entry)
