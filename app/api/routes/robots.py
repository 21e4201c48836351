"""The robots: pose, believed and true room, module, behaviour, activations."""

from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter

from app.api.deps import ContainerDep, CurrentUser
from app.api.errors import responses
from app.api.schemas import PosePublic, RobotPublic, RobotsPublic
from app.core.robot_state import RobotState, RobotStatus
from app.core.telemetry import RobotTelemetry

router = APIRouter(prefix="/api", tags=["robots"])

OFFLINE_AFTER = timedelta(seconds=60)


@router.get("/robots", response_model=RobotsPublic, responses=responses(401))
async def list_robots(user: CurrentUser, container: ContainerDep) -> RobotsPublic:
    """Every robot: its last state, refreshed by live telemetry when this process has it."""
    now = container.clock.now()
    data = []
    states = await container.robots.all()
    # a robot of a world process that no worker has written about yet is still shown
    known_ids = {s.id for s in states}
    states += [
        RobotState(id=rid, status=RobotStatus.OFFLINE, step=0, updated_at=now)
        for rid in sorted(container.hub.last_robot)
        if rid not in known_ids
    ]
    for state in states:
        last = container.hub.last_robot.get(state.id)
        live = RobotTelemetry.from_json(last) if last else None
        stale = state.updated_at is None or now - state.updated_at > OFFLINE_AFTER
        if live is not None:
            pose = (
                PosePublic(x=live.pose.x, y=live.pose.y, heading=live.pose.heading)
                if live.pose
                else None
            )
            data.append(
                RobotPublic(
                    id=state.id,
                    status=live.status,
                    pose=pose,
                    believed_room=live.believed_room,
                    true_room=live.true_room,
                    module=live.module,
                    behaviour=live.behaviour,
                    carrying=live.carrying,
                    delivery_id=live.delivery_id,
                    step=live.step,
                    activations=dict(live.activations),
                    threshold=live.threshold,
                    updated_at=live.at,
                )
            )
            continue
        known = state.x is not None and state.y is not None and state.heading is not None
        data.append(
            RobotPublic(
                id=state.id,
                status=RobotStatus.OFFLINE if stale else state.status,
                pose=PosePublic(x=state.x, y=state.y, heading=state.heading) if known else None,
                believed_room=state.believed_room,
                true_room=state.true_room,
                module=state.module,
                behaviour=state.behaviour,
                carrying=state.carrying,
                delivery_id=None,
                step=state.step,
                activations={},
                threshold=None,
                updated_at=state.updated_at,
            )
        )
    return RobotsPublic(data=data, count=len(data))
