"""The API's request and response bodies (``XCreate`` / ``XPublic`` / ``XsPublic``)."""

from __future__ import annotations

from pydantic import BaseModel, Field


class HealthPublic(BaseModel):
    """``GET /healthz``: ``ok`` when the database answers and its schema is at head."""

    status: str = Field(examples=["ok"], description="ok or degraded")
    database: str = Field(description="ok, unreachable or outdated")
    schema_revision: str | None = Field(description="the database's migration revision")
    head_revision: str = Field(description="the newest migration this code knows")
    detail: str | None = None
