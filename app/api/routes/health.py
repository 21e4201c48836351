"""``GET /healthz``."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from app.api.deps import ContainerDep
from app.api.schemas import HealthPublic
from app.db.health import check_database

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    response_model=HealthPublic,
    responses={503: {"model": HealthPublic, "description": "database unreachable or outdated"}},
)
async def healthz(container: ContainerDep, response: Response) -> HealthPublic:
    """Whether the service can do its work: the database answers and is migrated."""
    health = await check_database(container.db)
    if health.ok:
        return HealthPublic(
            status="ok",
            database="ok",
            schema_revision=health.revision,
            head_revision=health.head,
        )
    response.status_code = status.HTTP_503_SERVICE_UNAVAILABLE
    return HealthPublic(
        status="degraded",
        database="unreachable" if not health.reachable else "outdated",
        schema_revision=health.revision,
        head_revision=health.head,
        detail=health.error or f"schema at {health.revision}, expected {health.head}",
    )
