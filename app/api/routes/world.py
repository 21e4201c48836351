"""Rooms, the office's geometry, doors and the simulation speed."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import ContainerDep, CurrentUser, OperatorUser
from app.api.errors import problem, responses
from app.api.schemas import (
    DoorPublic,
    DoorUpdate,
    LightPublic,
    RegionPublic,
    RoomPublic,
    RoomsPublic,
    SpeedPublic,
    SpeedUpdate,
    SpotPublic,
    WallPublic,
    WorldPublic,
)
from app.office.service import RoomState, UnknownRoom

router = APIRouter(prefix="/api", tags=["world"])


def room_public(room: RoomState) -> RoomPublic:
    return RoomPublic(
        name=room.name,
        display_name=room.display_name or room.name,
        colour=room.colour,
        door_open=room.door_open,
        door_changed_at=room.door_changed_at,
    )


@router.get("/rooms", response_model=RoomsPublic, responses=responses(401))
async def list_rooms(user: CurrentUser, container: ContainerDep) -> RoomsPublic:
    """Every room with its door's colour and state."""
    rooms = await container.office.rooms()
    return RoomsPublic(data=[room_public(r) for r in rooms], count=len(rooms))


@router.get("/world", response_model=WorldPublic, responses=responses(401))
async def get_world(user: CurrentUser, container: ContainerDep) -> WorldPublic:
    """The office's geometry (mm), with the doors' current state."""
    world = container.office.world
    wishes = await container.office.door_wishes()
    return WorldPublic(
        name=world.name,
        size=world.size,
        walls=[WallPublic(a=w.a, b=w.b) for w in world.walls],
        regions=[
            RegionPublic(name=r.name, display_name=r.label, kind=r.kind, rect=r.rect)
            for r in world.regions
        ],
        doors=[
            DoorPublic(room=d.room, colour=d.colour, a=d.a, b=d.b, open=wishes[d.room])
            for d in world.doors
        ],
        lights=[LightPublic(room=li.room, at=li.at, intensity=li.intensity) for li in world.lights],
        objects=[
            SpotPublic(name=o.name, room=o.room, at=o.at, radius=o.radius) for o in world.objects
        ],
    )


@router.post(
    "/world/doors/{room}",
    response_model=RoomPublic,
    responses=responses(400, 401, 403, 404, 413, 422),
)
async def set_door(
    room: str, body: DoorUpdate, operator: OperatorUser, container: ContainerDep
) -> RoomPublic:
    """Open or close a room's door (operators only); the robot sees it at its next step."""
    try:
        state = await container.office.set_door(room, body.open, operator.id)
    except UnknownRoom as exc:
        raise problem(404, str(exc), loc=("path", "room"), type_="not_found") from exc
    return room_public(state)


@router.get("/world/speed", response_model=SpeedPublic, responses=responses(401))
async def get_speed(user: CurrentUser, container: ContainerDep) -> SpeedPublic:
    """The simulation speed factor."""
    return SpeedPublic(speed=await container.office.speed())


@router.put(
    "/world/speed", response_model=SpeedPublic, responses=responses(400, 401, 403, 413, 422)
)
async def set_speed(
    body: SpeedUpdate, operator: OperatorUser, container: ContainerDep
) -> SpeedPublic:
    """Set the simulation speed (operators only): 1 = real time, 0 = as fast as possible."""
    speed = await container.office.set_speed(body.speed)
    return SpeedPublic(speed=speed)
