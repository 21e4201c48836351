"""The API's request and response bodies (``XCreate`` / ``XPublic`` / ``XsPublic``)."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    model_validator,
)

from app.core.limits import MAX_NOTE_LENGTH
from app.core.modules import ModuleName
from app.core.robot_state import RobotStatus
from app.core.roles import Role
from app.scheduler.model import DeliveryStatus, FeedbackKind

# ---------------------------------------------------------------------------------------
# Strict input types: a field takes exactly its JSON type (no "600" for a number, no
# true for 1), and text takes no control characters or unpaired surrogates, which no
# user means and which some databases refuse (a NUL in PostgreSQL text).

_BAD_TEXT = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]")
_BAD_NAME = re.compile(r"[\x00-\x1f\x7f\ud800-\udfff]")


def _clean_text(value: str) -> str:
    if _BAD_TEXT.search(value):
        raise ValueError(
            "must not contain control characters (other than tab and line breaks) "
            "or unpaired surrogates"
        )
    return value


def _clean_name(value: str) -> str:
    if _BAD_NAME.search(value):
        raise ValueError("must not contain control characters or unpaired surrogates")
    return value


Text = Annotated[StrictStr, AfterValidator(_clean_text)]
"""Free text (notes, reasons)."""
Name = Annotated[StrictStr, AfterValidator(_clean_name)]
"""A one-line name (rooms, subtasks, parameter values)."""

_RFC3339 = re.compile(
    r"^(\d{4}-\d{2}-\d{2})[Tt](\d{2}:\d{2}:\d{2})(\.\d{1,9})?([Zz]|[+-]\d{2}:\d{2})$"
)


def _rfc3339(value: object) -> datetime:
    """An RFC 3339 date-time with a ``T`` and an offset (``Z`` or ``±hh:mm``), nothing else."""
    if not isinstance(value, str):
        raise ValueError("must be an RFC 3339 date-time string, e.g. 2026-12-15T10:00:00Z")
    match = _RFC3339.fullmatch(value)
    if match is None:
        raise ValueError(
            "must be RFC 3339 with a 'T' and a timezone offset (Z or ±hh:mm), "
            "e.g. 2026-12-15T10:00:00Z or 2026-12-15T11:00:00+01:00"
        )
    day, time, fraction, offset = match.groups()
    fraction = (fraction or "")[:7]  # Python keeps microseconds
    offset = "+00:00" if offset in ("Z", "z") else offset
    try:
        # in UTC, as stored (also refuses instants out of range once in UTC)
        return datetime.fromisoformat(f"{day}T{time}{fraction}{offset}").astimezone(UTC)
    except (ValueError, OverflowError) as exc:
        raise ValueError(f"not a valid date-time: {exc}") from None


Rfc3339 = Annotated[datetime, BeforeValidator(_rfc3339)]
"""A deadline as a client writes it: RFC 3339 with ``T`` and an offset."""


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

    username: StrictStr = Field(
        min_length=2,
        max_length=64,
        pattern=r"^[A-Za-z0-9_.-]+$",
        description="unique without regard to case",
    )
    password: Text = Field(
        min_length=10,
        max_length=256,
        description="at least 10 characters and not easy to guess (common passwords, "
        "keyboard walks, repeats and the user name are refused)",
    )
    role: Role = Role.MEMBER
    home_room: Name | None = Field(None, max_length=32)


class UserUpdate(BaseModel):
    """``PATCH /api/users/{name}`` (operators only): any of the three, at least one."""

    model_config = ConfigDict(extra="forbid")

    active: StrictBool | None = Field(
        None, description="false disables the account: its tokens and live feeds end at once"
    )
    role: Role | None = None
    password: Text | None = Field(
        None,
        min_length=10,
        max_length=256,
        description="a new password (a reset): every token of the account is revoked",
    )

    @model_validator(mode="after")
    def _something(self) -> UserUpdate:
        if self.active is None and self.role is None and self.password is None:
            raise ValueError("give at least one of active, role, password")
        return self


class PasswordChange(BaseModel):
    """``PUT /api/me/password``: one's own password, knowing the current one."""

    model_config = ConfigDict(extra="forbid")

    current: Text = Field(min_length=1, max_length=256)
    new: Text = Field(
        min_length=10,
        max_length=256,
        description="the rules of a new account's password; other sessions are signed out",
    )


class UserPublic(BaseModel):
    """An account as others may see it."""

    id: int
    username: str
    role: Role
    home_room: str | None
    created_at: datetime
    active: bool = True


class UsersPublic(BaseModel):
    data: list[UserPublic]
    count: int


class RoomPublic(BaseModel):
    """A room: its door's colour and whether the door is open."""

    name: str
    display_name: str = Field(description="what people call it, e.g. 'Mail room' (else the id)")
    colour: str
    door_open: bool
    door_changed_at: datetime | None


class RoomsPublic(BaseModel):
    data: list[RoomPublic]
    count: int


class DoorUpdate(BaseModel):
    """``POST /api/world/doors/{room}``."""

    model_config = ConfigDict(extra="forbid")

    open: StrictBool


class SpeedUpdate(BaseModel):
    """``PUT /api/world/speed``: 1 = real time, 0 = as fast as possible, up to 100."""

    model_config = ConfigDict(extra="forbid")

    speed: float = Field(ge=0, le=100, allow_inf_nan=False, strict=True)


class SpeedPublic(BaseModel):
    speed: float


class WallPublic(BaseModel):
    a: tuple[float, float]
    b: tuple[float, float]


class RegionPublic(BaseModel):
    name: str
    display_name: str = Field(description="what people call it (else the id)")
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


# ---------------------------------------------------------------------------------------
# Deliveries and the queue

NOTE_MAX = MAX_NOTE_LENGTH


class DeliveryCreate(BaseModel):
    """``POST /api/deliveries``: give ``deadline`` (RFC 3339) or ``due_in_s``, not both."""

    model_config = ConfigDict(extra="forbid")

    command: StrictStr = Field("deliver", min_length=1, max_length=32, pattern=r"^[a-z][a-z0-9_]*$")
    from_room: Name | None = Field(None, min_length=1, max_length=32)
    to_room: Name = Field(min_length=1, max_length=32)
    deadline: Rfc3339 | None = Field(
        None, description="RFC 3339 with a 'T' and an offset, e.g. 2026-12-15T10:00:00Z"
    )
    due_in_s: StrictInt | None = Field(
        None, gt=0, le=30 * 24 * 3600, description="seconds from now (a whole number)"
    )
    note: Text | None = Field(None, max_length=NOTE_MAX)

    @model_validator(mode="after")
    def _one_deadline(self) -> DeliveryCreate:
        if (self.deadline is None) == (self.due_in_s is None):
            raise ValueError("give exactly one of deadline (RFC 3339) or due_in_s (seconds)")
        return self


class FeedbackCreate(BaseModel):
    """``POST /api/deliveries/{id}/feedback``."""

    model_config = ConfigDict(extra="forbid")

    kind: FeedbackKind
    note: Text | None = Field(None, max_length=NOTE_MAX)


class ModuleCallIn(BaseModel):
    """One module of a subtask: its name and its parameters (``room``: a room or
    ``$from`` / ``$to``)."""

    model_config = ConfigDict(extra="forbid")

    module: StrictStr = Field(
        min_length=1,
        max_length=32,
        pattern=r"^[a-z][a-z0-9_]*$",
        examples=[ModuleName.GO_TO_ROOM.value],
    )
    params: dict[
        Annotated[StrictStr, Field(max_length=32)], Annotated[Name, Field(max_length=32)]
    ] = Field(default_factory=dict, max_length=8, examples=[{"room": "$from"}])


class SubtaskIn(BaseModel):
    """One subtask of a definition: a name and its modules in order."""

    model_config = ConfigDict(extra="forbid")

    name: Name = Field(min_length=1, max_length=32)
    modules: list[ModuleCallIn] = Field(min_length=1, max_length=16)


class DefinitionIn(BaseModel):
    """A command's module sequence, as the library stores it."""

    model_config = ConfigDict(extra="forbid")

    subtasks: list[SubtaskIn] = Field(min_length=1, max_length=16)

    def as_json(self) -> dict[str, Any]:
        """The plain JSON form the library and the planner read."""
        return self.model_dump(mode="json")


class SequenceSupply(BaseModel):
    """``POST /api/deliveries/{id}/sequence``: the module sequence for a ``needs_input`` task."""

    model_config = ConfigDict(extra="forbid")

    definition: DefinitionIn


class PriorityPublic(BaseModel):
    """Eq (3)-(4) term by term: ``total = deadline + order + location + feedback``."""

    deadline: float
    order: float
    location: float
    feedback: float
    total: float
    remaining_s: float = Field(description="t_i: seconds to the deadline (0 when overdue)")
    order_rank: int = Field(description="O_i: submission order among open tasks")


class ModulePublic(BaseModel):
    module: str
    params: dict[str, str]
    state: str = Field(description="done, current or pending")


class SubtaskPublic(BaseModel):
    index: int
    name: str
    done: bool
    modules: list[ModulePublic]


class EventPublic(BaseModel):
    id: int
    kind: str
    at: datetime
    data: dict[str, Any]
    robot_id: str | None


class EtaPublic(BaseModel):
    """When the planner expects the delivery's steps (RFC 3339; null when unknown)."""

    pickup_at: datetime | None = Field(description="its parcel picked up (null: unknown or done)")
    delivered_at: datetime | None = Field(description="delivered (null: unknown)")


class DeliveryPublic(BaseModel):
    """A delivery as its owner or an operator sees it."""

    id: int
    owner: str
    command: str
    from_room: str | None
    to_room: str
    deadline: datetime
    note: str | None
    created_at: datetime
    updated_at: datetime
    status: DeliveryStatus
    late: bool
    feedback: FeedbackKind | None
    hold_until: datetime | None
    attempts: int
    failure_reason: str | None
    finished_at: datetime | None
    picked_up_at: datetime | None = Field(
        None, description="when the robot had the object (first subtask finished)"
    )
    delivered_at: datetime | None = Field(None, description="when it was delivered (done only)")
    lateness_s: float | None = Field(
        None, description="seconds delivered after the deadline; negative: early"
    )
    robot_id: str | None
    status_text: str = Field("", description="what it is doing now, in words")
    position_reason: str | None = Field(
        None, description="why it is where it is in the queue, in one sentence (open ones)"
    )
    checkpoint: int = Field(description="index of the last finished subtask (-1: none)")
    module_index: int
    library_version: int | None
    position: int | None = Field(description="1-based place in the dispatch order")
    dispatch: str | None = Field(description="in_progress, ready, held or needs_input")
    priority: PriorityPublic | None
    sequence: list[SubtaskPublic]
    eta: EtaPublic = Field(description="the optimiser's estimates (optimise mode)")
    events: list[EventPublic] = Field(
        default_factory=list, description="the newest events, oldest first (see events_older)"
    )
    events_older: int | None = Field(
        None,
        description="older events exist: pass this as events_before to read the page before",
    )


class DeliveriesPublic(BaseModel):
    data: list[DeliveryPublic]
    count: int
    next_cursor: int | None = Field(
        None, description="more match: pass this as cursor for the next (older) page"
    )


class QueueItemPublic(BaseModel):
    """One open delivery in dispatch order; other people's notes are never shown."""

    position: int
    id: int
    owner: str
    mine: bool
    command: str
    from_room: str | None
    to_room: str
    deadline: datetime
    status: DeliveryStatus
    late: bool
    feedback: FeedbackKind | None
    robot_id: str | None
    dispatch: str
    priority: PriorityPublic
    position_reason: str = Field("", description="why it is where it is, in one sentence")


class QueuePublic(BaseModel):
    data: list[QueueItemPublic]
    count: int


class CatalogueModulePublic(BaseModel):
    """One behaviour-network module of the catalogue (``app.core.modules``)."""

    name: str
    params: list[str] = Field(description="the parameters it requires (and accepts)")
    grip_delta: int = Field(description="+1 grips an object, -1 lets one go, 0 neither")
    ends: str = Field(description="where it leaves the robot: room_param, corridor, same_place")
    plannable: bool = Field(description="a library definition may use it")
    reflex: bool = Field(description="takes the wheels for a few steps whatever the work")


class CataloguePublic(BaseModel):
    """``GET /api/modules``: every module the robots run, in catalogue order."""

    data: list[CatalogueModulePublic]
    count: int


class LibraryEntryPublic(BaseModel):
    command: str
    version: int
    definition: dict[str, Any]
    created_at: datetime
    created_by: int | None
    reason: str | None


class LibraryPublic(BaseModel):
    data: list[LibraryEntryPublic]
    count: int


class LibrarySequencePublic(BaseModel):
    """A command's newest library entry expanded for one pair of rooms (what a task of it
    from ``from_room`` to ``to_room`` would run); every module is ``pending``."""

    command: str
    version: int
    from_room: str | None
    to_room: str
    sequence: list[SubtaskPublic]


class LibraryUpdate(BaseModel):
    """``PUT /api/library/{command}``: a new version of a command's definition."""

    model_config = ConfigDict(extra="forbid")

    definition: DefinitionIn
    reason: Text | None = Field(None, max_length=NOTE_MAX)


class PosePublic(BaseModel):
    x: float = Field(description="mm")
    y: float = Field(description="mm")
    heading: float = Field(description="radians, counter-clockwise from +x")


class RobotPublic(BaseModel):
    """A robot's last known state (ground truth is for display only)."""

    id: str
    status: RobotStatus = Field(description="what the robot is doing (RobotStatus)")
    pose: PosePublic | None
    believed_room: str | None = Field(description="what the robot believes, from door colours")
    true_room: str | None = Field(description="ground truth, for display and metrics")
    module: str | None
    behaviour: str | None
    carrying: int | None = Field(description="the delivery whose object it holds")
    delivery_id: int | None = None
    step: int
    activations: dict[str, float] = Field(default_factory=dict)
    threshold: float | None = None
    updated_at: datetime | None


class RobotsPublic(BaseModel):
    data: list[RobotPublic]
    count: int
