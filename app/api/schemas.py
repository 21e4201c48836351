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
