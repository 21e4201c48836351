"""The API's request and response bodies (``XCreate`` / ``XPublic`` / ``XsPublic``)."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from app.core.roles import Role


class HealthPublic(BaseModel):
    """``GET /healthz``: ``ok`` when the database answers and its schema is at head."""

    status: str = Field(examples=["ok"], description="ok or degraded")
    database: str = Field(description="ok, unreachable or outdated")
    schema_revision: str | None = Field(description="the database's migration revision")
    head_revision: str = Field(description="the newest migration this code knows")
    detail: str | None = None


class TokenPublic(BaseModel):
    """A bearer token (OAuth2 password flow)."""

    access_token: str
    token_type: str = "bearer"
    expires_at: datetime


class UserCreate(BaseModel):
    """``POST /api/users`` (operators only)."""

    model_config = ConfigDict(extra="forbid")

    username: str = Field(min_length=2, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    password: str = Field(min_length=8, max_length=256)
    role: Role = Role.MEMBER
    home_room: str | None = Field(None, max_length=32)


class UserPublic(BaseModel):
    """An account as others may see it."""

    id: int
    username: str
    role: Role
    home_room: str | None
    created_at: datetime


class UsersPublic(BaseModel):
    data: list[UserPublic]
    count: int


class RoomPublic(BaseModel):
    """A room: its door's colour and whether the door is open."""

    name: str
    colour: str
    door_open: bool
    door_changed_at: datetime | None


class RoomsPublic(BaseModel):
    data: list[RoomPublic]
    count: int


class DoorUpdate(BaseModel):
    """``POST /api/world/doors/{room}``."""

    model_config = ConfigDict(extra="forbid")

    open: bool


class SpeedUpdate(BaseModel):
    """``PUT /api/world/speed``: 1 = real time, 0 = as fast as possible, up to 100."""

    model_config = ConfigDict(extra="forbid")

    speed: float = Field(ge=0, le=100)


class SpeedPublic(BaseModel):
    speed: float


class WallPublic(BaseModel):
    a: tuple[float, float]
    b: tuple[float, float]


class RegionPublic(BaseModel):
    name: str
    kind: str = Field(description="room or corridor")
    rect: tuple[float, float, float, float] = Field(description="x0, y0, x1, y1 in mm")


class DoorPublic(BaseModel):
    room: str
    colour: str
    a: tuple[float, float]
    b: tuple[float, float]
    open: bool


class LightPublic(BaseModel):
    room: str
    at: tuple[float, float]
    intensity: float


class SpotPublic(BaseModel):
    name: str
    room: str
    at: tuple[float, float]
    radius: float


class WorldPublic(BaseModel):
    """The office's geometry in mm (y up), for drawing the map."""

    name: str
    size: tuple[float, float]
    walls: list[WallPublic]
    regions: list[RegionPublic]
    doors: list[DoorPublic]
    lights: list[LightPublic]
    objects: list[SpotPublic]
