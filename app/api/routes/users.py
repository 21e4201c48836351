"""Accounts, managed by operators."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, status

from app.accounts.service import AccountError, LastOperator, UnknownUser, User, UsernameTaken
from app.api.deps import ContainerDep, OperatorUser
from app.api.errors import problem, responses
from app.api.schemas import UserCreate, UserPublic, UsersPublic, UserUpdate

router = APIRouter(prefix="/api/users", tags=["users"])


def user_public(user: User) -> UserPublic:
    return UserPublic(
        id=user.id,
        username=user.username,
        role=user.role,
        home_room=user.home_room,
        created_at=user.created_at,
        active=user.active,
    )


@router.post(
    "",
    response_model=UserPublic,
    status_code=status.HTTP_201_CREATED,
    responses=responses(400, 401, 403, 409, 413, 422),
)
async def create_user(
    body: UserCreate, operator: OperatorUser, container: ContainerDep
) -> UserPublic:
    """Create a member or an operator (operators only)."""
    if body.home_room is not None and body.home_room not in container.room_names:
        raise problem(
            422,
            f"unknown room {body.home_room!r}; valid rooms: {', '.join(container.room_names)}",
            loc=("body", "home_room"),
            type_="value_error",
        )
    try:
        user = await container.accounts.create_user(
            body.username, body.password, body.role, body.home_room
        )
    except UsernameTaken as exc:
        raise problem(status.HTTP_409_CONFLICT, exc.message, loc=("body", "username")) from exc
    except AccountError as exc:
        raise problem(422, exc.message, loc=("body", exc.field), type_="value_error") from exc
    return user_public(user)


@router.get("", response_model=UsersPublic, responses=responses(401, 403))
async def list_users(operator: OperatorUser, container: ContainerDep) -> UsersPublic:
    """Every account (operators only)."""
    users = await container.accounts.list_users()
    return UsersPublic(data=[user_public(u) for u in users], count=len(users))


Username = Annotated[str, Path(min_length=2, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]


@router.patch(
    "/{username}", response_model=UserPublic, responses=responses(400, 401, 403, 404, 409, 413, 422)
)
async def update_user(
    username: Username, body: UserUpdate, operator: OperatorUser, container: ContainerDep
) -> UserPublic:
    """Enable or disable an account, change its role, or reset its password (operators).

    Disabling or a reset revokes every token of the account at once: its open pages
    sign out and its live feeds end.  The last active operator cannot be disabled or
    made a member (409).
    """
    try:
        user, _revoked = await container.accounts.update_user(
            username, active=body.active, role=body.role, password=body.password
        )
    except UnknownUser as exc:
        raise problem(404, exc.message, loc=("path", "username"), type_="not_found") from exc
    except LastOperator as exc:
        raise problem(409, exc.message, loc=("body", exc.field), type_="conflict") from exc
    except AccountError as exc:
        raise problem(422, exc.message, loc=("body", exc.field), type_="value_error") from exc
    return user_public(user)
