"""The robots: pose, believed and true room, module, behaviour, activations."""

from __future__ import annotations

from datetime import datetime, timedelta

from fastapi import APIRouter

from app.api.deps import ContainerDep, CurrentUser
from app.api.errors import responses
from app.api.schemas import PosePublic, RobotPublic, RobotsPublic
from app.core.robot_state import RobotStatus

router = APIRouter(prefix="/api", tags=["robots"])

OFFLINE_AFTER = timedelta(seconds=60)


@router.get("/robots", response_model=RobotsPublic, responses=responses(401))
async def list_robots(user: CurrentUser, container: ContainerDep) -> RobotsPublic:
    """Every robot: its last state, refreshed by live telemetry when this process has it."""
    now = container.clock.now()
    data = []
    for state in await container.robots.all():
        live = container.hub.last_robot.get(state.id, {})
        pose = live.get("pose") or (
            {"x": state.x, "y": state.y, "heading": state.heading}
            if state.x is not None and state.y is not None and state.heading is not None
            else None
        )
        stale = state.updated_at is None or now - state.updated_at > OFFLINE_AFTER
        data.append(
            RobotPublic(
                id=state.id,
                status=(
                    RobotStatus.OFFLINE if stale and not live else live.get("status", state.status)
                ),
                pose=PosePublic(**pose) if pose else None,
                believed_room=live.get("believed_room", state.believed_room),
                true_room=live.get("true_room", state.true_room),
                module=live.get("module", state.module),
                behaviour=live.get("behaviour", state.behaviour),
                carrying=live.get("carrying", state.carrying),
                delivery_id=live.get("delivery_id"),
                step=int(live.get("step", state.step)),
                activations=live.get("activations", {}),
                threshold=live.get("threshold"),
                updated_at=_parse(live.get("at")) or state.updated_at,
            )
        )
    return RobotsPublic(data=data, count=len(data))


def _parse(value: object) -> datetime | None:
    return datetime.fromisoformat(value) if isinstance(value, str) else None
