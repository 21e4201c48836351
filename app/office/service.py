"""Doors and the simulation speed: operators' wishes, stored, then applied by the workers.

The database holds what an operator asked for (``door_states``, ``runtime_settings``);
each robot worker applies it to its simulated world at its next step, so API processes
and worker processes need not share memory.  Every change is published on the live feed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import select

from app.core.clock import Clock
from app.db.engine import Database
from app.db.tables import DoorStateRow, RuntimeSettingRow
from app.events import WORLD, EventHub, LiveEvent
from app.robot.world import World

SPEED_KEY = "sim_speed"


class UnknownRoom(LookupError):
    """The room is not in the world; ``valid`` lists those that are."""

    def __init__(self, room: str, valid: tuple[str, ...]) -> None:
        super().__init__(f"unknown room {room!r}; valid rooms: {', '.join(valid)}")
        self.room = room
        self.valid = valid


@dataclass(frozen=True, slots=True)
class RoomState:
    """A room, its door's colour and whether the door is open now."""

    name: str
    colour: str
    door_open: bool
    door_changed_at: datetime | None
    display_name: str = ""
    """What people call the room (the world file's ``display_name``, else its id)."""


class OfficeService:
    """Rooms, door wishes and the speed factor, in the database.

    ``on_change`` is called after a door or speed change is stored (the robot workers
    of this process apply it at once instead of at their next poll).
    """

    def __init__(
        self,
        db: Database,
        clock: Clock,
        world: World,
        hub: EventHub,
        default_speed: float,
        on_change: Callable[[], None] | None = None,
    ) -> None:
        self._db = db
        self._clock = clock
        self.world = world
        self._hub = hub
        self._default_speed = default_speed
        self._on_change = on_change or (lambda: None)

    def check_room(self, room: str) -> None:
        """Raise :class:`UnknownRoom` unless ``room`` is one of the world's rooms."""
        if room not in self.world.rooms:
            raise UnknownRoom(room, self.world.rooms)

    async def door_wishes(self) -> dict[str, bool]:
        """Every room's door: open (True) or closed, as operators last set it."""
        async with self._db.read_session() as session:
            rows = {r.room: r for r in await session.scalars(select(DoorStateRow))}
        return {
            door.room: rows[door.room].open if door.room in rows else door.open
            for door in self.world.doors
        }

    async def rooms(self) -> list[RoomState]:
        async with self._db.read_session() as session:
            rows = {r.room: r for r in await session.scalars(select(DoorStateRow))}
        out = []
        labels = self.world.display_names()
        for door in self.world.doors:
            row = rows.get(door.room)
            out.append(
                RoomState(
                    name=door.room,
                    colour=door.colour,
                    door_open=row.open if row else door.open,
                    door_changed_at=row.updated_at if row else None,
                    display_name=labels.get(door.room, door.room),
                )
            )
        return out

    async def set_door(self, room: str, open_: bool, actor_id: int | None) -> RoomState:
        """Ask for ``room``'s door to be open or closed; workers apply it within a step."""
        self.check_room(room)
        now = self._clock.now()
        async with self._db.session.begin() as session:
            row = await session.get(DoorStateRow, room)
            if row is None:
                session.add(
                    DoorStateRow(room=room, open=open_, updated_at=now, updated_by=actor_id)
                )
            else:
                row.open, row.updated_at, row.updated_by = open_, now, actor_id
        self._hub.publish(LiveEvent(WORLD, {"type": "door", "room": room, "open": open_}))
        self._on_change()
        colour = self.world.door_colour(room)
        return RoomState(room, colour, open_, now, self.world.display_names().get(room, room))

    async def speed(self) -> float:
        """The simulation speed factor (1 = real time, 0 = as fast as possible)."""
        async with self._db.read_session() as session:
            row = await session.get(RuntimeSettingRow, SPEED_KEY)
        return float(row.value["speed"]) if row else self._default_speed

    async def set_speed(self, speed: float) -> float:
        if speed < 0:
            raise ValueError("speed must be >= 0")
        now = self._clock.now()
        async with self._db.session.begin() as session:
            row = await session.get(RuntimeSettingRow, SPEED_KEY)
            if row is None:
                session.add(
                    RuntimeSettingRow(key=SPEED_KEY, value={"speed": speed}, updated_at=now)
                )
            else:
                row.value, row.updated_at = {"speed": speed}, now
        self._hub.publish(LiveEvent(WORLD, {"type": "speed", "speed": speed}))
        self._on_change()
        return speed
