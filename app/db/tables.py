"""The schema: users, tokens, robots, deliveries (the queue), events, library, travel costs.

Table classes are named ``…Row``; they are persistence, not the domain model.  The
constraint naming convention keeps Alembic migrations stable across databases.
"""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    CheckConstraint,
    Enum,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    func,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from app.core.roles import Role
from app.db.types import UTCDateTime
from app.scheduler.estimates import KEY_CHARS
from app.scheduler.model import DeliveryStatus, FeedbackKind

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

# BIGINT primary keys autoincrement on PostgreSQL; SQLite only does so for INTEGER.
BigId = BigInteger().with_variant(Integer(), "sqlite")


def _enum(enum_cls: type[StrEnum], name: str) -> Enum:
    """A portable enum column: VARCHAR plus a named CHECK constraint, storing values."""
    return Enum(
        enum_cls,
        name=name,
        native_enum=False,
        create_constraint=True,
        length=16,
        values_callable=lambda members: [m.value for m in members],
        validate_strings=True,
    )


class Base(DeclarativeBase):
    """Declarative base carrying the naming convention."""

    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map = {datetime: UTCDateTime(), dict[str, Any]: JSON()}


class UserRow(Base):
    """An account: a member or an operator."""

    __tablename__ = "users"
    # names are unique without regard to case ("Alice" cannot sit beside "alice")
    __table_args__ = (Index("uq_users_username_lower", func.lower("username"), unique=True),)

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    role: Mapped[Role] = mapped_column(_enum(Role, "user_role"))
    home_room: Mapped[str | None] = mapped_column(String(32))
    is_active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime]


class TokenRow(Base):
    """A bearer token, stored as a hash; revoked by setting ``revoked_at``."""

    __tablename__ = "tokens"

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime]
    expires_at: Mapped[datetime]
    revoked_at: Mapped[datetime | None]


class StreamTicketRow(Base):
    """A single-use ticket for opening the live feed; deleted when used or expired."""

    __tablename__ = "stream_tickets"

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    ticket_hash: Mapped[str] = mapped_column(String(64), unique=True)
    token_hash: Mapped[str] = mapped_column(String(64))
    expires_at: Mapped[datetime] = mapped_column(index=True)


class RobotRow(Base):
    """A robot and its last known state (written by its worker)."""

    __tablename__ = "robots"

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    status: Mapped[str] = mapped_column(String(16), default="parked")
    believed_room: Mapped[str | None] = mapped_column(String(32))
    true_room: Mapped[str | None] = mapped_column(String(32))
    x: Mapped[float | None] = mapped_column(Float)
    y: Mapped[float | None] = mapped_column(Float)
    heading: Mapped[float | None] = mapped_column(Float)
    module: Mapped[str | None] = mapped_column(String(32))
    behaviour: Mapped[str | None] = mapped_column(String(64))
    carrying: Mapped[int | None] = mapped_column(BigInteger)
    step: Mapped[int] = mapped_column(BigInteger, default=0)
    snapshot: Mapped[dict[str, Any] | None]
    heartbeat_at: Mapped[datetime | None]
    updated_at: Mapped[datetime]


class DeliveryRow(Base):
    """A queue item q_i: the user's fields and the planner's management fields."""

    __tablename__ = "deliveries"
    __table_args__ = (
        CheckConstraint("from_room <> to_room", name="distinct_rooms"),
        CheckConstraint("checkpoint >= -1", name="checkpoint_range"),
        Index("ix_deliveries_open", "status", "robot_id"),
        Index("ix_deliveries_next_room", "next_room", "status"),
        CheckConstraint("module_index >= 0", name="module_index_range"),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    # user fields
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"), index=True)
    command: Mapped[str] = mapped_column(String(32))
    from_room: Mapped[str | None] = mapped_column(String(32))
    to_room: Mapped[str] = mapped_column(String(32))
    deadline: Mapped[datetime]
    note: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime]
    # management fields
    status: Mapped[DeliveryStatus] = mapped_column(_enum(DeliveryStatus, "delivery_status"))
    priority: Mapped[float] = mapped_column(Float, default=0.0)
    feedback: Mapped[FeedbackKind | None] = mapped_column(_enum(FeedbackKind, "feedback_kind"))
    feedback_at: Mapped[datetime | None]
    hold_until: Mapped[datetime | None]
    # when the current hold began: repeated Wait never extends it past wait_max_s after it
    hold_started_at: Mapped[datetime | None]
    checkpoint: Mapped[int] = mapped_column(Integer, default=-1)
    # the module of subtask checkpoint+1 the robot is at
    module_index: Mapped[int] = mapped_column(Integer, default=0)
    # Pos_j of Eq (5): where the next subtask goes (indexed: the planner looks tasks up by it)
    next_room: Mapped[str | None] = mapped_column(String(32))
    # held by its robot but left for another task by Eq (5); resumes from its checkpoint
    suspended: Mapped[bool] = mapped_column(Boolean, default=False)
    sequence: Mapped[dict[str, Any] | None]
    library_version: Mapped[int | None] = mapped_column(Integer)
    late: Mapped[bool] = mapped_column(Boolean, default=False)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    failure_reason: Mapped[str | None] = mapped_column(Text)
    finished_at: Mapped[datetime | None]
    # claim by one robot at a time: a lease with a fencing token
    robot_id: Mapped[str | None] = mapped_column(ForeignKey("robots.id"))
    lease_token: Mapped[int] = mapped_column(BigInteger, default=0)
    lease_expires_at: Mapped[datetime | None]
    # the optimiser's estimates (None: unknown)
    eta_pickup_at: Mapped[datetime | None]
    eta_delivered_at: Mapped[datetime | None]
    updated_at: Mapped[datetime]


class DeliveryEventRow(Base):
    """One entry of a delivery's append-only history; ``id`` orders all events."""

    __tablename__ = "delivery_events"

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    delivery_id: Mapped[int | None] = mapped_column(
        ForeignKey("deliveries.id", ondelete="CASCADE"), index=True
    )
    at: Mapped[datetime]
    kind: Mapped[str] = mapped_column(String(32))
    robot_id: Mapped[str | None] = mapped_column(String(32))
    actor_id: Mapped[int | None] = mapped_column(BigInteger)
    data: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class LibraryEntryRow(Base):
    """One version of the basic behaviour library's entry for a command type."""

    __tablename__ = "library_entries"
    __table_args__ = (
        UniqueConstraint("command", "version", name="uq_library_entries_command_version"),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    command: Mapped[str] = mapped_column(String(32), index=True)
    version: Mapped[int] = mapped_column(Integer)
    definition: Mapped[dict[str, Any]]
    created_at: Mapped[datetime]
    created_by: Mapped[int | None] = mapped_column(BigInteger)
    reason: Mapped[str | None] = mapped_column(Text)


class TravelCostRow(Base):
    """The planner's learned cost, in steps, of a module between two places."""

    __tablename__ = "travel_costs"

    origin: Mapped[str] = mapped_column(String(KEY_CHARS), primary_key=True)
    target: Mapped[str] = mapped_column(String(32), primary_key=True)
    mean_steps: Mapped[float] = mapped_column(Float)
    samples: Mapped[int] = mapped_column(Integer)


class DoorStateRow(Base):
    """The operator's wish for a door (open or closed); workers apply it to the world."""

    __tablename__ = "door_states"

    room: Mapped[str] = mapped_column(String(32), primary_key=True)
    open: Mapped[bool] = mapped_column(Boolean)
    updated_at: Mapped[datetime]
    updated_by: Mapped[int | None] = mapped_column(BigInteger)


class RuntimeSettingRow(Base):
    """Settings an operator changes while the service runs (e.g. the simulation speed)."""

    __tablename__ = "runtime_settings"

    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[dict[str, Any]]
    updated_at: Mapped[datetime]


class WorldCheckpointRow(Base):
    """The latest checkpoint of a world process's office (one row per world name)."""

    __tablename__ = "world_checkpoints"

    world: Mapped[str] = mapped_column(String(64), primary_key=True)
    step: Mapped[int] = mapped_column(BigInteger)
    state: Mapped[dict[str, Any]]
    updated_at: Mapped[datetime]


class WebhookOutboxRow(Base):
    """A notice waiting to be POSTed to ``ERRAND_WEBHOOK_URL`` (durable: retried until
    delivered or given up).  ``event_id`` is the delivery event it comes from: one row per
    notice however many processes saw it."""

    __tablename__ = "webhook_outbox"

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    event_id: Mapped[int] = mapped_column(BigInteger, unique=True)
    kind: Mapped[str] = mapped_column(String(32))
    payload: Mapped[dict[str, Any]]
    created_at: Mapped[datetime]
    next_attempt_at: Mapped[datetime | None] = mapped_column(index=True)
    """When to try next; None once delivered or given up."""
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    delivered_at: Mapped[datetime | None]
    last_error: Mapped[str | None] = mapped_column(String(200))


class RobotStatusRow(Base):
    """A robot's status from ``at`` on (a row per change, as its worker saves it): the
    statistics' share of time working, waiting and parked."""

    __tablename__ = "robot_status_log"

    id: Mapped[int] = mapped_column(BigId, primary_key=True)
    robot_id: Mapped[str] = mapped_column(String(32), index=True)
    status: Mapped[str] = mapped_column(String(32))
    at: Mapped[datetime] = mapped_column(index=True)
